// Names of the scene's objects over the view: one HTML label per object, placed above the
// object's top each time a frame is drawn (they do not catch the pointer).
import * as THREE from 'three';

export class Labels {
  constructor(parent) {
    this.layer = document.createElement('div');
    this.layer.id = 'labels';
    parent.appendChild(this.layer);
    this.items = new Map();              // id -> element
  }

  // objects: Map id -> {group, local (points in the object frame)}; camera, canvas rect
  update(objects, camera, rect) {
    for (const [id, el] of this.items) if (!objects.has(id)) { el.remove(); this.items.delete(id); }
    const v = new THREE.Vector3();
    const box = new THREE.Box3();
    for (const [id, o] of objects) {
      let el = this.items.get(id);
      if (!el) {
        el = document.createElement('div');
        el.className = 'label';
        el.dataset.id = id;
        el.textContent = id.replace(/_/g, ' ');
        this.layer.appendChild(el);
        this.items.set(id, el);
      }
      box.setFromObject(o.group);
      if (box.isEmpty()) { el.hidden = true; continue; }
      box.getCenter(v);
      v.y = box.max.y;                   // three.js y is up
      if (!o.movable) v.x = box.max.x - 0.05 * (box.max.x - box.min.x);   // a table: near its front edge (ROS +x)
      v.project(camera);
      el.hidden = v.z > 1 || v.z < -1;
      el.style.transform = `translate(-50%, -120%) translate(${rect.left + ((v.x + 1) / 2) * rect.width}px, ` +
        `${rect.top + ((1 - v.y) / 2) * rect.height}px)`;
    }
  }

  positions() {
    return [...this.items].map(([id, el]) => { const r = el.getBoundingClientRect(); return { id, x: r.left + r.width / 2, y: r.bottom, hidden: el.hidden, text: el.textContent }; });
  }
}
