// The default view: the camera placed so that every object of the scene (and the robot's
// base) is in the part of the view the panel leaves free, seen from the front and above,
// from the side where no box hides behind the robot.
import * as THREE from 'three';

// points: THREE.Vector3 (three.js frame) to show (their bounding sphere, times margin, fits);
// azimuth: degrees from the front (ROS +x,
// three.js +x) towards ROS +y (three.js -z); returns {position, target}
export function fitView(camera, points, { azimuth = 30, margin = 0.9, elevation = 40, width, height, panel = 0 } = {}) {
  const box = new THREE.Box3().setFromPoints(points);
  const target = box.getCenter(new THREE.Vector3());
  const radius = Math.max(0.3, box.getBoundingSphere(new THREE.Sphere()).radius);
  const az = -THREE.MathUtils.degToRad(azimuth);
  const el = THREE.MathUtils.degToRad(elevation);
  const dir = new THREE.Vector3(Math.cos(el) * Math.cos(az), Math.sin(el), Math.cos(el) * Math.sin(az));
  // the distance at which the sphere fits the narrower of the free view's two angles
  const vfov = THREE.MathUtils.degToRad(camera.fov);
  const free = Math.max(0.3, (width - panel) / width);
  const hfov = 2 * Math.atan(Math.tan(vfov / 2) * (width / height) * free);
  const dist = margin * radius / Math.sin(Math.min(vfov, hfov) / 2);
  return { position: target.clone().add(dir.multiplyScalar(dist)), target };
}
