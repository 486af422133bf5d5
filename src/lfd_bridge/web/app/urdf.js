// The robot of a URDF as three.js objects: links with their visual geometry (box, cylinder,
// sphere, STL / Collada meshes from package:// URLs, served by the web twin node under
// /package/, loaded with three.js's own STLLoader and ColladaLoader; a mesh that cannot be
// loaded is drawn as the link's collision primitive, if it has one, else as the primitives
// of the same link in the `fallback` URDF: robot_description when this is the display
// description), joints (revolute, continuous, prismatic, fixed; mimic) that setJoints() moves.
// Everything is in the ROS frame (x forward, z up); the caller puts the robot under a group
// that turns ROS axes into three.js axes.
import * as THREE from 'three';
import { STLLoader } from 'three/addons/loaders/STLLoader.js';
import { ColladaLoader } from 'three/addons/loaders/ColladaLoader.js';

function numbers(text, n, fallback) {
  if (!text) return fallback.slice();
  const v = text.trim().split(/\s+/).map(Number);
  return v.length === n && v.every(Number.isFinite) ? v : fallback.slice();
}

function originOf(el) {
  const o = el ? el.querySelector(':scope > origin') : null;
  return {
    xyz: numbers(o && o.getAttribute('xyz'), 3, [0, 0, 0]),
    rpy: numbers(o && o.getAttribute('rpy'), 3, [0, 0, 0]),
  };
}

export function applyOrigin(obj, origin) {
  obj.position.set(...origin.xyz);
  // URDF rpy: fixed-axis roll, pitch, yaw = Rz(yaw) Ry(pitch) Rx(roll)
  obj.quaternion.setFromEuler(new THREE.Euler(origin.rpy[0], origin.rpy[1], origin.rpy[2], 'ZYX'));
}

export function packageUrl(filename) {
  const m = /^package:\/\/([^/]+)\/(.+)$/.exec(filename);
  if (m) return `/package/${m[1]}/${m[2]}`;
  return null;
}

const stlLoader = new STLLoader();
const daeLoader = new ColladaLoader();
const meshCache = new Map();

// A COLLADA file made with a modelling tool often brings that tool's camera and lamps (each
// of the KR 6's files has Blender's): rviz draws only the geometry, and so does the page (a
// lamp per link would light the scene anew and cost every frame). A light or camera with
// child nodes leaves an empty group with its transform in its place.
function geometryOnly(scene) {
  const drop = [];
  scene.traverse((o) => { if (o !== scene && (o.isLight || o.isCamera)) drop.push(o); });
  for (const o of drop) {
    const parent = o.parent;
    if (o.children.length) {
      const keep = new THREE.Group();
      keep.name = o.name;
      keep.position.copy(o.position);
      keep.quaternion.copy(o.quaternion);
      keep.scale.copy(o.scale);
      for (const c of [...o.children]) keep.add(c);
      parent.add(keep);
    }
    parent.remove(o);
  }
  return scene;
}

function loadMesh(url) {
  if (!meshCache.has(url)) {
    meshCache.set(url, new Promise((resolve, reject) => {
      const lower = url.toLowerCase();
      if (lower.endsWith('.stl')) stlLoader.load(url, (g) => resolve({ geometry: g }), undefined, reject);
      else if (lower.endsWith('.dae')) daeLoader.load(url, (c) => resolve({ scene: geometryOnly(c.scene) }), undefined, reject);
      else reject(new Error(`unsupported mesh ${url}`));
    }));
  }
  return meshCache.get(url);
}

export class Robot {
  constructor(xmlText, { opacity = 1.0, tint = null, fallback = null } = {}) {
    const doc = new DOMParser().parseFromString(xmlText, 'application/xml');
    const robot = doc.querySelector('robot');
    if (!robot) throw new Error('robot_description is not a URDF');
    // links of the fallback URDF (robot_description) by name: their primitives stand in
    // for a mesh that cannot be loaded
    this.fallbackLinks = new Map();
    const other = fallback ? new DOMParser().parseFromString(fallback, 'application/xml').querySelector('robot') : null;
    for (const l of other ? other.querySelectorAll(':scope > link') : []) this.fallbackLinks.set(l.getAttribute('name'), l);
    this.name = robot.getAttribute('name');
    this.root = new THREE.Group();
    this.root.name = `robot:${this.name}`;
    this.links = new Map();
    this.joints = new Map();
    this.pending = [];
    this.opacity = opacity;
    this.tint = tint;
    this.materials = new Map();
    this.meshes = { requested: 0, loaded: 0, failed: [], primitives: 0 };
    for (const m of robot.querySelectorAll(':scope > material')) {
      const c = m.querySelector('color');
      if (c) this.materials.set(m.getAttribute('name'), numbers(c.getAttribute('rgba'), 4, [0.7, 0.7, 0.7, 1]));
    }
    for (const l of robot.querySelectorAll(':scope > link')) {
      const group = new THREE.Group();
      group.name = l.getAttribute('name');
      this.links.set(group.name, group);
      for (const v of l.querySelectorAll(':scope > visual')) this.addVisual(group, v, l);
    }
    const children = new Set();
    for (const j of robot.querySelectorAll(':scope > joint')) {
      const parent = j.querySelector('parent').getAttribute('link');
      const child = j.querySelector('child').getAttribute('link');
      children.add(child);
      const frame = new THREE.Group();
      applyOrigin(frame, originOf(j));
      const motion = new THREE.Group();
      frame.add(motion);
      const childLink = this.links.get(child);
      if (childLink) motion.add(childLink);
      const parentLink = this.links.get(parent);
      if (parentLink) parentLink.add(frame);
      const axis = new THREE.Vector3(...numbers(j.querySelector('axis')?.getAttribute('xyz'), 3, [1, 0, 0])).normalize();
      const limit = j.querySelector('limit');
      const mimic = j.querySelector('mimic');
      this.joints.set(j.getAttribute('name'), {
        name: j.getAttribute('name'), type: j.getAttribute('type'), axis, motion, parent, child,
        lower: limit ? Number(limit.getAttribute('lower') || 0) : 0,
        upper: limit ? Number(limit.getAttribute('upper') || 0) : 0,
        mimic: mimic ? { joint: mimic.getAttribute('joint'), multiplier: Number(mimic.getAttribute('multiplier') ?? 1),
                          offset: Number(mimic.getAttribute('offset') ?? 0) } : null,
        value: 0,
      });
    }
    for (const [name, link] of this.links) if (!children.has(name)) this.root.add(link);
    this.ready = Promise.allSettled(this.pending);
  }

  material(visual) {
    let rgba = [0.72, 0.72, 0.75, 1];
    const m = visual.querySelector(':scope > material');
    if (m) {
      const c = m.querySelector('color');
      if (c) rgba = numbers(c.getAttribute('rgba'), 4, rgba);
      else if (this.materials.has(m.getAttribute('name'))) rgba = this.materials.get(m.getAttribute('name'));
    }
    const color = new THREE.Color(rgba[0], rgba[1], rgba[2]);
    if (this.tint) color.lerp(new THREE.Color(this.tint), 0.6);
    const opacity = Math.min(rgba[3], this.opacity);
    return new THREE.MeshStandardMaterial({ color, roughness: 0.55, metalness: 0.15, transparent: opacity < 1,
                                            opacity, depthWrite: opacity >= 1 });
  }

  addVisual(group, visual, link = null, material = null) {
    const holder = new THREE.Group();
    applyOrigin(holder, originOf(visual));
    group.add(holder);
    const geom = visual.querySelector(':scope > geometry');
    if (!geom) return;
    material = material || this.material(visual);
    const box = geom.querySelector('box');
    const cyl = geom.querySelector('cylinder');
    const sphere = geom.querySelector('sphere');
    const mesh = geom.querySelector('mesh');
    if (box || cyl || sphere) this.meshes.primitives += 1;
    if (box) {
      const s = numbers(box.getAttribute('size'), 3, [0.01, 0.01, 0.01]);
      holder.add(new THREE.Mesh(new THREE.BoxGeometry(...s), material));
    } else if (cyl) {
      const g = new THREE.CylinderGeometry(Number(cyl.getAttribute('radius')), Number(cyl.getAttribute('radius')),
                                           Number(cyl.getAttribute('length')), 32);
      g.rotateX(Math.PI / 2);                        // URDF cylinders run along z
      holder.add(new THREE.Mesh(g, material));
    } else if (sphere) {
      holder.add(new THREE.Mesh(new THREE.SphereGeometry(Number(sphere.getAttribute('radius')), 24, 16), material));
    } else if (mesh) {
      const url = packageUrl(mesh.getAttribute('filename') || '');
      const scale = numbers(mesh.getAttribute('scale'), 3, [1, 1, 1]);
      if (!url) return;
      holder.scale.set(...scale);
      this.meshes.requested += 1;
      const ownColours = !visual.querySelector(':scope > material');
      this.pending.push(loadMesh(url).then((m) => {
        if (m.geometry) {
          if (!m.geometry.hasAttribute('normal')) m.geometry.computeVertexNormals();
          holder.add(new THREE.Mesh(m.geometry, material));
        } else if (m.scene) {
          const copy = m.scene.clone(true);
          // the loader turns a Z_UP file to three.js's Y up; a link frame is Z up (as in rviz):
          // Z_UP data stay as they are, Y_UP data are turned up
          copy.rotation.set(Math.abs(m.scene.rotation.x + Math.PI / 2) < 1e-9 ? 0 : Math.PI / 2, 0, 0);
          // a COLLADA file's own colours stay unless the URDF gives the link a material
          copy.traverse((o) => { if (o.isMesh && (!ownColours || this.tint || this.opacity < 1)) o.material = material; });
          holder.add(copy);
        }
        this.meshes.loaded += 1;
      }, (err) => {
        this.meshes.failed.push(url);
        console.warn(`mesh ${url}: ${err && err.message || err}; drawn as the link's collision primitive`);
        group.remove(holder);
        const primitive = (e) => !e.querySelector(':scope > geometry > mesh');
        let stand = link ? [...link.querySelectorAll(':scope > collision')].filter(primitive) : [];
        const same = link && this.fallbackLinks.get(link.getAttribute('name'));
        if (!stand.length && same) stand = [...same.querySelectorAll(':scope > visual')].filter(primitive);
        for (const c of stand) this.addVisual(group, c, null, material);
      }));
    }
  }

  // joint values by name (arrays of names and positions, as in sensor_msgs/JointState)
  setJoints(names, positions) {
    for (let i = 0; i < names.length; i++) {
      const j = this.joints.get(names[i]);
      if (j && Number.isFinite(positions[i])) j.value = positions[i];
    }
    for (const j of this.joints.values()) {
      let q = j.value;
      if (j.mimic && this.joints.has(j.mimic.joint)) q = this.joints.get(j.mimic.joint).value * j.mimic.multiplier + j.mimic.offset;
      if (j.type === 'revolute' || j.type === 'continuous') j.motion.quaternion.setFromAxisAngle(j.axis, q);
      else if (j.type === 'prismatic') j.motion.position.copy(j.axis).multiplyScalar(q);
    }
  }

  meshStats() {
    return { ...this.meshes, failed: [...this.meshes.failed] };
  }

  link(name) {
    return this.links.get(name);
  }
}
