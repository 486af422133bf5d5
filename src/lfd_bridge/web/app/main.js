// The web twin: the robot cell in three.js, live from ROS through the rosbridge endpoint of
// the node that served this page; a demonstration with the mouse (or a WebXR controller)
// recorded through the recording service; planning, a preview of the plan with its stages,
// and (operator profile) execution on the control server.
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';
import { VRButton } from 'three/addons/webxr/VRButton.js';
import { Robot } from './urdf.js';
import { Rosbridge } from './rosbridge.js';
import { Session } from './session.js';
import { Labels } from './labels.js';
import { fitView } from './view_fit.js';

const $ = (id) => document.getElementById(id);
const GRAB = 1, RELEASE = 2;
const LIFT = 0.03;                 // m a carried object floats above its support
const WHEEL_DEG = 0.05;            // degrees of turn per wheel delta unit (a notch of 100: 5 deg)
const MOVABLE_MAX = 0.4;           // m: objects larger than this (tables, walls) stay put
const PATH_CHUNK = 20;             // path poses sent in one record_path call while dragging
const PATH_RESEND = 500;           // ... and when a recording is made again (undo, after Plan)
const PATH_STEP = 1e-5;            // m: a pointer move shorter than this (and no turn) adds no path pose

const S = {
  config: null, ros: null, robot: null, ghost: null,
  objects: new Map(),              // id -> object record
  held: null,                      // id of the object the recording holds
  drag: null,                      // the pointer or controller carrying it
  events: [],                      // the demonstration: {kind, object, pose, before}; a path: {kind: 'path',
                                   // object, poses, times, before, line}
  pathMode: false,                 // path mode: a drag records the held box's path (a trajectory keyframe)
  recording: { id: '', open: false, live: '', chain: Promise.resolve() },   // live: started, not ended
  checks: new Map(),               // keyframe index -> verdict of its place (the recording service's check)
  keyframes: [],
  plan: null, preview: null,
  mode: 'demo',                    // demo | preview | execute
  joints: { names: [], positions: [] },
  controlLog: [], controlSeq: 0,   // the control server's lines about commands (~control_messages)
  latencies: [],
  fps: 0,
  frames: 0,
};

// -- three.js scene (the ROS frame under `world`: x forward, y left, z up) ---------------------
// a software renderer (SwiftShader, llvmpipe: no GPU) draws without multisampling, which
// costs it most of its frame time; ?antialias=1 or 0 overrides
function gpuName() {
  try {
    const gl = document.createElement('canvas').getContext('webgl2') || document.createElement('canvas').getContext('webgl');
    const info = gl.getExtension('WEBGL_debug_renderer_info');
    return String(gl.getParameter(info ? info.UNMASKED_RENDERER_WEBGL : gl.RENDERER));
  } catch (e) { return 'unknown'; }
}
const GPU = gpuName();
const SOFTWARE = /swiftshader|llvmpipe|softpipe|software/i.test(GPU);
const AA = new URLSearchParams(location.search).get('antialias');
const renderer = new THREE.WebGLRenderer({ antialias: AA === null ? !SOFTWARE : AA === '1' });
// a software renderer fills pixels on the CPU, which the page's WebSocket traffic shares:
// it draws at most SOFTWARE_PIXELS (the view is scaled up); ?pixelratio= overrides
const SOFTWARE_PIXELS = 0.5e6;
const PIXEL_RATIO = new URLSearchParams(location.search).get('pixelratio');
function pixelRatio() {
  if (PIXEL_RATIO !== null && Number(PIXEL_RATIO) > 0) return Number(PIXEL_RATIO);
  if (!SOFTWARE) return window.devicePixelRatio;
  return Math.min(window.devicePixelRatio, Math.sqrt(SOFTWARE_PIXELS / (window.innerWidth * window.innerHeight)));
}
renderer.setPixelRatio(pixelRatio());
renderer.setSize(window.innerWidth, window.innerHeight);
renderer.xr.enabled = true;
$('view').appendChild(renderer.domElement);
const scene = new THREE.Scene();
scene.background = new THREE.Color(0xe8ecf1);
const camera = new THREE.PerspectiveCamera(45, window.innerWidth / window.innerHeight, 0.02, 50);
camera.position.set(1.5, 0.95, 1.1);     // ROS (1.5, -1.1, 0.95)
const PANEL = 360;                              // px of the side panel: the view's centre moves left of it
function frame() {
  const w = window.innerWidth, h = window.innerHeight;
  camera.aspect = w / h;
  if (w > 2 * PANEL) camera.setViewOffset(w, h, PANEL / 2, 0, w, h); else camera.clearViewOffset();
  camera.updateProjectionMatrix();
  renderer.setPixelRatio(pixelRatio());
  renderer.setSize(w, h);
}
const world = new THREE.Group();
world.rotation.x = -Math.PI / 2;
scene.add(world);
scene.add(new THREE.HemisphereLight(0xffffff, 0x8090a0, 1.6));
const sun = new THREE.DirectionalLight(0xffffff, 1.6);
sun.position.set(2, 4, 3);
scene.add(sun);
const grid = new THREE.GridHelper(4, 40, 0xb0b8c0, 0xccd2d8);
grid.position.y = -0.752;
scene.add(grid);
const controls = new OrbitControls(camera, renderer.domElement);
controls.addEventListener('change', () => { S.dirty = true; });
controls.addEventListener('start', () => { if (S.view) S.view.auto = false; });   // the user turns the view

function ros2three(v) { return world.localToWorld(new THREE.Vector3(v.x, v.y, v.z)); }
function three2ros(v) { return world.worldToLocal(v.clone()); }

// -- helpers: poses ---------------------------------------------------------------------------
function poseMsg(p) {
  return { position: { x: p.p.x, y: p.p.y, z: p.p.z }, orientation: { x: p.q.x, y: p.q.y, z: p.q.z, w: p.q.w } };
}
function fromMsg(m) {
  const q = new THREE.Quaternion(m.orientation.x, m.orientation.y, m.orientation.z, m.orientation.w);
  if (q.lengthSq() < 1e-12) q.set(0, 0, 0, 1);
  return { p: new THREE.Vector3(m.position.x, m.position.y, m.position.z), q: q.normalize() };
}
function clonePose(p) { return { p: p.p.clone(), q: p.q.clone() }; }
function matrixOf(p) { return new THREE.Matrix4().compose(p.p, p.q, new THREE.Vector3(1, 1, 1)); }
function poseOfMatrix(m) {
  const p = new THREE.Vector3(), q = new THREE.Quaternion(), s = new THREE.Vector3();
  m.decompose(p, q, s);
  return { p, q };
}
function yawDeg(q) {
  const e = new THREE.Euler().setFromQuaternion(q, 'ZYX');
  return THREE.MathUtils.radToDeg(e.z);
}
function fmt(v, d = 1) { return (v >= 0 ? ' ' : '') + v.toFixed(d); }

// -- planning scene objects --------------------------------------------------------------------
function shapePoints(shape) {
  const pts = [];
  const d = shape.dims;
  if (shape.kind === 'box') {
    for (const sx of [-1, 1]) for (const sy of [-1, 1]) for (const sz of [-1, 1]) pts.push(new THREE.Vector3(sx * d[0] / 2, sy * d[1] / 2, sz * d[2] / 2));
  } else if (shape.kind === 'cylinder' || shape.kind === 'cone') {
    for (let i = 0; i < 16; i++) {
      const a = (i / 16) * 2 * Math.PI;
      for (const sz of [-1, 1]) pts.push(new THREE.Vector3(d[1] * Math.cos(a), d[1] * Math.sin(a), sz * d[0] / 2));
    }
  } else if (shape.kind === 'sphere') {
    for (const sx of [-1, 1]) for (const sy of [-1, 1]) for (const sz of [-1, 1]) pts.push(new THREE.Vector3(sx * d[0], sy * d[0], sz * d[0]));
  } else if (shape.kind === 'mesh') {
    const step = Math.max(1, Math.floor(shape.vertices.length / 300));
    for (let i = 0; i < shape.vertices.length; i += step) pts.push(shape.vertices[i].clone());
  }
  return pts.map((p) => p.applyMatrix4(shape.matrix));
}

function buildObject(co, color) {
  const group = new THREE.Group();
  group.name = `object:${co.id}`;
  const shapes = [];
  const mat = new THREE.MeshStandardMaterial({ color: color ? new THREE.Color(color.r, color.g, color.b) : 0x8899aa,
                                              roughness: 0.6, metalness: 0.05 });
  (co.primitives || []).forEach((prim, i) => {
    const d = prim.dimensions || [];
    const pm = matrixOf(fromMsg((co.primitive_poses || [])[i] || { position: { x: 0, y: 0, z: 0 }, orientation: { w: 1, x: 0, y: 0, z: 0 } }));
    let geom = null, kind = null;
    if (prim.type === 1) { geom = new THREE.BoxGeometry(d[0], d[1], d[2]); kind = 'box'; }
    else if (prim.type === 2) { geom = new THREE.SphereGeometry(d[0], 24, 16); kind = 'sphere'; }
    else if (prim.type === 3) { geom = new THREE.CylinderGeometry(d[1], d[1], d[0], 32).rotateX(Math.PI / 2); kind = 'cylinder'; }
    else if (prim.type === 4) { geom = new THREE.ConeGeometry(d[1], d[0], 32).rotateX(Math.PI / 2); kind = 'cone'; }
    if (!geom) return;
    const mesh = new THREE.Mesh(geom, mat);
    mesh.matrixAutoUpdate = false;
    mesh.matrix.copy(pm);
    const edges = new THREE.LineSegments(new THREE.EdgesGeometry(geom), new THREE.LineBasicMaterial({ color: 0x333333, transparent: true, opacity: 0.35 }));
    edges.matrixAutoUpdate = false;
    edges.matrix.copy(pm);
    group.add(mesh, edges);
    shapes.push({ kind, dims: d, matrix: pm });
  });
  (co.meshes || []).forEach((m, i) => {
    const pm = matrixOf(fromMsg((co.mesh_poses || [])[i] || { position: { x: 0, y: 0, z: 0 }, orientation: { w: 1, x: 0, y: 0, z: 0 } }));
    const vertices = (m.vertices || []).map((v) => new THREE.Vector3(v.x, v.y, v.z));
    const index = [];
    for (const t of m.triangles || []) index.push(...t.vertex_indices);
    const geom = new THREE.BufferGeometry().setFromPoints(vertices);
    geom.setIndex(index);
    geom.computeVertexNormals();
    const mesh = new THREE.Mesh(geom, mat);
    mesh.matrixAutoUpdate = false;
    mesh.matrix.copy(pm);
    group.add(mesh);
    shapes.push({ kind: 'mesh', vertices, matrix: pm });
  });
  const local = shapes.flatMap(shapePoints);
  const box = new THREE.Box3().setFromPoints(local.length ? local : [new THREE.Vector3()]);
  const size = box.getSize(new THREE.Vector3());
  return { id: co.id, group, shapes, local, material: mat, movable: Math.max(size.x, size.y, size.z) <= MOVABLE_MAX,
           scenePose: fromMsg({ position: co.pose.position, orientation: co.pose.orientation }), demoPose: null, previewPose: null };
}

function displayedPose(o) { return o.previewPose || o.demoPose || o.scenePose; }

function placeGroup(o) {
  S.dirty = true;
  const p = displayedPose(o);
  o.group.position.copy(p.p);
  o.group.quaternion.copy(p.q);
}

function applyWorld(world_, colors, full) {
  const colorOf = new Map((colors || []).map((c) => [c.id, c.color]));
  const previous = new Map(S.objects);
  if (full) {
    for (const o of S.objects.values()) world.remove(o.group);
    S.objects.clear();
  }
  for (const co of world_.collision_objects || []) {
    const op = co.operation;
    if (op === 1) {                                              // REMOVE
      const ids = co.id ? [co.id] : [...S.objects.keys()];
      for (const id of ids) { const o = S.objects.get(id); if (o) { world.remove(o.group); S.objects.delete(id); } }
      continue;
    }
    if (op === 3 && S.objects.has(co.id)) {                      // MOVE
      S.objects.get(co.id).scenePose = fromMsg(co.pose);
      placeGroup(S.objects.get(co.id));
      continue;
    }
    const old = S.objects.get(co.id) || previous.get(co.id);
    const rec = buildObject(co, colorOf.get(co.id) || (old && { r: old.material.color.r, g: old.material.color.g, b: old.material.color.b }));
    if (old) { rec.demoPose = old.demoPose; rec.previewPose = old.previewPose; world.remove(old.group); }
    S.objects.set(co.id, rec);
    world.add(rec.group);
    placeGroup(rec);
  }
  for (const [id, c] of colorOf) {
    const o = S.objects.get(id);
    if (o) o.material.color.setRGB(c.r, c.g, c.b);
  }
  $('objects').textContent = `${S.objects.size} objects`;
  highlight();
  S.dirty = true;
}

// -- footprints, supports, setting down ---------------------------------------------------------
function worldPoints(o, pose) {
  const m = matrixOf(pose);
  return o.local.map((p) => p.clone().applyMatrix4(m));
}

function hull(points) {
  const pts = points.map((p) => [p.x, p.y]).sort((a, b) => a[0] - b[0] || a[1] - b[1]);
  if (pts.length < 3) return pts;
  const cross = (o, a, b) => (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
  const lower = [], upper = [];
  for (const p of pts) { while (lower.length >= 2 && cross(lower[lower.length - 2], lower[lower.length - 1], p) <= 0) lower.pop(); lower.push(p); }
  for (let i = pts.length - 1; i >= 0; i--) { const p = pts[i]; while (upper.length >= 2 && cross(upper[upper.length - 2], upper[upper.length - 1], p) <= 0) upper.pop(); upper.push(p); }
  return lower.slice(0, -1).concat(upper.slice(0, -1));
}

function overlaps(a, b, margin = 1e-4) {
  for (const poly of [a, b]) {
    for (let i = 0; i < poly.length; i++) {
      const p = poly[i], q = poly[(i + 1) % poly.length];
      const n = [q[1] - p[1], p[0] - q[0]];
      const len = Math.hypot(n[0], n[1]);
      if (len < 1e-12) continue;
      const proj = (P) => P.map((v) => (v[0] * n[0] + v[1] * n[1]) / len);
      const pa = proj(a), pb = proj(b);
      if (Math.max(...pa) < Math.min(...pb) + margin || Math.max(...pb) < Math.min(...pa) + margin) return false;
    }
  }
  return true;
}

// the orientation with the object's axis nearest the vertical made exactly vertical (a box
// set down rests on a face)
function settle(q) {
  const m = new THREE.Matrix4().makeRotationFromQuaternion(q);
  const axes = [new THREE.Vector3(), new THREE.Vector3(), new THREE.Vector3()];
  m.extractBasis(axes[0], axes[1], axes[2]);
  let best = axes[0];
  for (const a of axes) if (Math.abs(a.z) > Math.abs(best.z)) best = a;
  const up = best.clone().multiplyScalar(Math.sign(best.z) || 1);
  const fix = new THREE.Quaternion().setFromUnitVectors(up, new THREE.Vector3(0, 0, 1));
  return fix.multiply(q).normalize();
}

// the height at which object o, at x, y with orientation q, rests on what is under it
function restingZ(o, pose) {
  const trial = { p: new THREE.Vector3(pose.p.x, pose.p.y, 0), q: pose.q };
  const pts = worldPoints(o, trial);
  const bottom = Math.min(...pts.map((p) => p.z));
  const foot = hull(pts);
  let top = 0, found = false;
  for (const other of S.objects.values()) {
    if (other === o || !other.local.length) continue;
    const op = worldPoints(other, displayedPose(other));
    if (overlaps(foot, hull(op))) {
      const t = Math.max(...op.map((p) => p.z));
      if (!found || t > top) { top = t; found = true; }
    }
  }
  return top - bottom;
}

// -- recording through the recording service -----------------------------------------------------
function status(text, kind = '') {
  const el = $('status');
  el.textContent = text;
  el.className = kind;
}

function queue(fn) {
  const run = S.recording.chain.then(fn);
  S.recording.chain = run.catch(() => {});
  return run;
}

function originMsg() {
  const o = S.config.task_origin;
  return { position: { x: o.position[0], y: o.position[1], z: o.position[2] },
           orientation: { x: o.orientation[0], y: o.orientation[1], z: o.orientation[2], w: o.orientation[3] } };
}

// this tab's recording: one of its own on the recording service, whatever the task name
// (another tab recording the same task has another); a replaced one is aborted
async function endLiveRecording() {
  const live = S.recording.live;
  S.recording.live = '';
  if (live) await S.ros.callService('finish_recording', { recording_id: live, abort: true }).catch(() => {});
}

async function openRecording() {
  if (S.recording.open) return;
  await endLiveRecording();
  const res = await S.ros.callService('start_recording', {
    task_name: taskName(), overwrite: true, unity_frame: false, task_origin: originMsg(),
  });
  if (!res.success) throw new Error(res.message);
  S.recording.id = res.recording_id;
  S.recording.live = res.recording_id;
  S.recording.open = true;
  S.session.save({ recording_id: res.recording_id, task_name: taskName() });
  for (const e of S.events) {                        // after an undo or a finished recording
    const r = await recordEvent(e);
    if (!r.success) throw new Error(r.message);
  }
}

function recordPath(object, poses, times) {
  return S.ros.callService('record_path', { recording_id: S.recording.id, object_id: object,
                                            poses: poses.map(poseMsg), times, speed: 0, position_tolerance: 0,
                                            rotation_tolerance: 0, unity_frame: false });
}

async function recordEvent(e) {
  if (e.kind !== 'path') {
    return S.ros.callService('record_event', { recording_id: S.recording.id, event: e.kind === 'grab' ? GRAB : RELEASE,
                                                object_id: e.object, pose: poseMsg(e.pose), unity_frame: false });
  }
  let res = null;
  for (let i = 0; i < e.poses.length; i += PATH_RESEND) {
    res = await recordPath(e.object, e.poses.slice(i, i + PATH_RESEND), e.times.slice(i, i + PATH_RESEND));
    if (!res.success) break;
  }
  return res;
}

function taskName() { return ($('task-name').value || S.config.task_name).trim(); }

function grab(id) {
  const o = S.objects.get(id);
  const pose = clonePose(displayedPose(o));
  const e = { kind: 'grab', object: id, pose, before: clonePose(pose) };
  S.held = id;
  highlight();
  return queue(async () => {
    await openRecording();
    const res = await recordEvent(e);
    if (!res.success) throw new Error(res.message);
    S.events.push(e);
    addKeyframe(e, res.keyframe_index);
  }).catch((err) => {
    if (S.held === id && !S.events.some((x) => x === e)) { S.held = null; highlight(); }
    status(`grab of ${id} refused: ${err.message}`, 'error');
    S.recording.open = false;
  });
}

function release(id, t0) {
  const o = S.objects.get(id);
  const before = S.events.filter((x) => x.object === id && x.kind === 'grab').slice(-1)[0];
  const pose = clonePose(displayedPose(o));
  const e = { kind: 'release', object: id, pose, before: before ? clonePose(before.pose) : clonePose(pose) };
  S.held = null;
  highlight();
  return queue(async () => {
    // carried along a path (its last part recorded just before): an undone place leaves it at the path's end
    const last = S.events[S.events.length - 1];
    if (last && last.kind === 'path' && last.object === id) e.before = clonePose(last.poses[last.poses.length - 1]);
    const sent = performance.now();
    const res = await recordEvent(e);
    e.timing = { sent: sent - t0, answered: performance.now() - t0 };
    if (!res.success) throw new Error(res.message);
    S.events.push(e);
    addKeyframe(e, res.keyframe_index, t0);
    checkPlaces();                                  // the verdict follows, a moment later
  }).catch((err) => {
    status(`release of ${id} refused: ${err.message}`, 'error');
    S.held = id;
    highlight();
  });
}

// -- path mode: the held box's path while it is dragged, sent in chunks, drawn as a line ----------
function pathLine(e) {
  if (!e.line) {
    e.line = new THREE.Line(new THREE.BufferGeometry(), new THREE.LineBasicMaterial({ color: 0xc2185b }));
    e.line.name = `path:${e.object}`;
    e.line.renderOrder = 1;
    world.add(e.line);
  }
  const pts = e.poses.concat(e.pending ? e.pending.poses : []).map((p) => p.p);
  e.line.geometry.dispose();
  e.line.geometry = new THREE.BufferGeometry().setFromPoints(pts);
  S.dirty = true;
}

function dropPathLine(e) {
  if (!e || !e.line) return;
  world.remove(e.line);
  e.line.geometry.dispose();
  e.line = null;
  S.dirty = true;
}

function pathText(e, res) {
  const pts = e.poses.map((p) => p.p);
  let length = 0;
  for (let i = 1; i < pts.length; i++) length += pts[i].distanceTo(pts[i - 1]);
  const kept = res ? `, ${res.kept_poses} kept` : '';
  return `${e.poses.length} poses${kept}, ${(length * 1000).toFixed(0)} mm, ${(e.times[e.times.length - 1] - e.times[0]).toFixed(2)} s`;
}

// a drag in path mode: the box's pose now, if it moved or turned since the last one
function samplePath() {
  const d = S.drag;
  if (!d || !d.path) return;
  const o = S.objects.get(d.id);
  const pose = clonePose(displayedPose(o));
  const all = d.path.e.poses.concat(d.path.e.pending.poses);
  const prev = all[all.length - 1];
  if (prev && prev.p.distanceTo(pose.p) < PATH_STEP && Math.abs(prev.q.dot(pose.q)) > 1 - 1e-12) return;
  const times = d.path.e.times.concat(d.path.e.pending.times);
  let t = performance.now() / 1000;
  if (times.length && t <= times[times.length - 1] + 1e-5) t = times[times.length - 1] + 1e-3;   // strictly later
  d.path.e.pending.poses.push(pose);
  d.path.e.pending.times.push(t);
  pathLine(d.path.e);
  if (d.path.e.pending.poses.length >= PATH_CHUNK) flushPath(d.path.e);
}

// send the poses not sent yet (a path's first call carries at least 2)
function flushPath(e, last = false) {
  const chunk = e.pending;
  if (!chunk.poses.length || (!e.sent && e.poses.length + chunk.poses.length < 2)) {
    if (last && !S.events.includes(e)) dropPathLine(e);       // a click, not a drag: no path
    return Promise.resolve();
  }
  e.pending = { poses: [], times: [] };
  e.sent = true;
  return queue(async () => {
    const res = await recordPath(e.object, chunk.poses, chunk.times);
    if (!res.success) throw new Error(res.message);
    const first = !S.events.includes(e);
    e.poses.push(...chunk.poses);
    e.times.push(...chunk.times);
    if (first) { S.events.push(e); addKeyframe(e, res.keyframe_index); }
    const li = [...$('keyframes').children].find((x) => Number(x.dataset.index) === res.keyframe_index);
    if (li) li.querySelector('.kf-pose').textContent = pathText(e, res);
    const kf = S.keyframes.find((k) => k.index === res.keyframe_index);
    if (kf) { kf.poses = e.poses.length; kf.kept = res.kept_poses; kf.received = res.path_poses; }
    pathLine(e);
  }).catch((err) => {
    status(`path of ${e.object} refused: ${err.message}`, 'error');
    if (!S.events.includes(e)) dropPathLine(e);
  });
}

function startPath(id) {
  const last = S.events[S.events.length - 1];
  // after an undone place the box is still held at its path's end: the path goes on
  const e = last && last.kind === 'path' && last.object === id ? last
    : { kind: 'path', object: id, poses: [], times: [], before: clonePose(displayedPose(S.objects.get(id))), line: null };
  e.pending = { poses: [], times: [] };
  e.sent = S.events.includes(e);
  return { e };
}

function addKeyframe(e, index, t0) {
  if (e.kind === 'path') {
    const li = document.createElement('li');
    li.dataset.index = index;
    li.innerHTML = '<span class="kf-type path">path</span>' + `<span class="kf-object">${e.object}</span>` +
      `<span class="kf-pose">${pathText(e)}</span><span class="kf-stage"></span><span class="kf-message"></span>`;
    $('keyframes').appendChild(li);
    S.keyframes.push({ index, type: 'trajectory', object: e.object, poses: e.poses.length });
    $('undo').disabled = false;
    status(`keyframe ${index}: trajectory ${e.object} (path mode: release to set it down)`);
    invalidatePlan();
    return;
  }
  const li = document.createElement('li');
  li.dataset.index = index;
  const p = e.pose.p;
  li.innerHTML = `<span class="kf-type ${e.kind === 'grab' ? 'pick' : 'place'}">${e.kind === 'grab' ? 'pick' : 'place'}</span>` +
    `<span class="kf-object">${e.object}</span>` +
    (e.kind === 'release' ? `<span class="kf-pose">x${fmt(p.x * 1000)} y${fmt(p.y * 1000)} z${fmt(p.z * 1000)} mm, yaw${fmt(yawDeg(e.pose.q))}°</span>` : '') +
    (e.kind === 'release' ? '<span class="kf-check pending">checking whether the robot can do this ...</span>' : '') +
    '<span class="kf-stage"></span><span class="kf-message"></span>';
  $('keyframes').appendChild(li);
  const kf = { index, type: e.kind === 'grab' ? 'pick' : 'place', object: e.object,
               position: [p.x, p.y, p.z], orientation: [e.pose.q.x, e.pose.q.y, e.pose.q.z, e.pose.q.w] };
  if (t0 !== undefined) {
    kf.latency_ms = performance.now() - t0;             // in the list (the DOM)
    if (e.timing) { kf.sent_ms = e.timing.sent; kf.answered_ms = e.timing.answered; }
    S.latencies.push(kf.latency_ms);
    requestAnimationFrame(() => { kf.frame_ms = performance.now() - t0; });   // the frame that shows it
  }
  S.releasePending = false;
  S.keyframes.push(kf);
  if (S.checks.has(index)) showCheck(S.checks.get(index));
  $('undo').disabled = false;
  status(`keyframe ${index}: ${kf.type} ${e.object}` + (kf.latency_ms !== undefined ? ` (${kf.latency_ms.toFixed(1)} ms)` : ''));
  invalidatePlan();
}

// -- the recording service's check of each place: can the robot do it (reach, something
// under the box, no penetration), in plain words; the planner's message behind a click
function showCheck(v) {
  S.checks.set(v.keyframe, v);
  const li = [...$('keyframes').children].find((x) => Number(x.dataset.index) === v.keyframe);
  const el = li && li.querySelector('.kf-check');
  if (!el) return;
  el.className = `kf-check ${v.state}`;
  el.textContent = '';
  el.title = v.text;                                 // the whole verdict, if the line cuts it
  const mark = { ok: '✓ ', problem: '✗ ', unchecked: '? ' }[v.state] || '';
  if (v.detail && v.state !== 'ok') {
    const d = document.createElement('details');
    const sum = document.createElement('summary');
    sum.textContent = mark + v.text;
    const pre = document.createElement('div');
    pre.className = 'kf-detail';
    pre.textContent = v.detail;
    d.append(sum, pre);
    el.appendChild(d);
  } else el.textContent = mark + v.text;
  li.classList.toggle('problem', v.state === 'problem');
}

function parseLog(text) {
  return (text || '').split('\n').filter((l) => l.trim()).map((l) => JSON.parse(l));
}

// one check call at a time: releases meanwhile are checked by the next one (the planner is
// shared with the recording's own answers, which must stay quick)
let checkSerial = 0, checking = null, checkAgain = false;
function checkPlaces(opts = {}) {
  if (checking) { checkAgain = true; return checking; }
  checking = checkPlacesNow(opts).finally(() => {
    checking = null;
    if (checkAgain) { checkAgain = false; checkPlaces(); }
  });
  return checking;
}

async function checkPlacesNow({ quiet = false } = {}) {
  const id = S.recording.id;
  if (!id || !S.config.can_record) return;
  const serial = ++checkSerial;
  try {
    const res = await S.ros.callService('get_task', { name: `recording/${id}` });
    if (id !== S.recording.id) return;
    if (!res.success) {                 // an older recording service: no checks
      for (const el of $('keyframes').querySelectorAll('.kf-check.pending')) { el.className = 'kf-check unchecked'; el.textContent = `not checked: ${res.message}`; }
      return;
    }
    let last = null;
    for (const e of parseLog(res.event_log)) {
      if (e.event === 'release' && e.check && e.keyframe < S.keyframes.length &&
          S.keyframes[e.keyframe].object === e.object) { showCheck(e.check); last = e.check; }
    }
    window.lfdTwin.checks = [...S.checks.values()];
    if (last && !quiet && serial === checkSerial && !S.drag && last.keyframe === S.keyframes.length - 1) {
      if (last.state === 'problem') status(`keyframe ${last.keyframe}: ${last.text}`, 'error');
      else if (last.state === 'ok') status(`keyframe ${last.keyframe}: ${last.text}`, 'ok');
    }
  } catch (err) {
    console.warn(`check of the places: ${err.message}`);
  }
}

// -- a reload: the demonstration in progress comes back from the recording service ----------------
async function restore() {
  const saved = S.session.load();
  if (!saved || !saved.recording_id) return;
  if (saved.task_name) $('task-name').value = saved.task_name;
  let res;
  try {
    res = await S.ros.callService('get_task', { name: `recording/${saved.recording_id}` });
  } catch (err) {
    status(`the demonstration of this tab cannot be restored: ${err.message}`, 'error');
    return;
  }
  if (!res.success) {
    S.session.clear();
    status(`the demonstration of this tab is gone from the recording service (${res.message}): demonstrate again`,
           'error');
    return;
  }
  const log = parseLog(res.event_log);
  const start = log.find((e) => e.event === 'start');
  const ended = log.some((e) => e.event === 'abort');
  if (!start || ended) { S.session.clear(); status('the demonstration of this tab was discarded: demonstrate again', 'error'); return; }
  const lastGrab = new Map();
  for (const e of log) {
    if (e.event === 'path') {                         // chunks of one path: one trajectory keyframe
      const poses = e.poses.map((v) => fromMsg({ position: { x: v[0], y: v[1], z: v[2] },
                                                 orientation: { x: v[3], y: v[4], z: v[5], w: v[6] } }));
      const times = e.times || poses.map(() => 0);
      const prev = S.events[S.events.length - 1];
      if (prev && prev.kind === 'path' && prev.object === e.object) {
        prev.poses.push(...poses); prev.times.push(...times);
        const li = $('keyframes').lastElementChild;
        if (li) li.querySelector('.kf-pose').textContent = pathText(prev);
        pathLine(prev);
        continue;
      }
      const ev = { kind: 'path', object: e.object, poses, times, before: clonePose(lastGrab.get(e.object) || poses[0]), line: null };
      S.events.push(ev);
      addKeyframe(ev, S.keyframes.length);
      pathLine(ev);
      continue;
    }
    if (e.event !== 'grab' && e.event !== 'release') continue;
    const pose = fromMsg({ position: { x: e.position[0], y: e.position[1], z: e.position[2] },
                           orientation: { x: e.orientation[0], y: e.orientation[1], z: e.orientation[2], w: e.orientation[3] } });
    const prior = S.events[S.events.length - 1];
    const ev = { kind: e.event, object: e.object, pose, before: clonePose(e.event === 'grab' ? pose : (lastGrab.get(e.object) || pose)) };
    if (e.event === 'release' && prior && prior.kind === 'path' && prior.object === e.object) ev.before = clonePose(prior.poses[prior.poses.length - 1]);
    if (e.event === 'grab') lastGrab.set(e.object, pose);
    S.events.push(ev);
    const o = S.objects.get(e.object);
    if (o) { o.demoPose = clonePose(pose); placeGroup(o); }
    addKeyframe(ev, S.keyframes.length);
    if (e.check) showCheck(e.check);
  }
  const open = !log.some((e) => e.event === 'complete');
  S.recording.id = saved.recording_id;
  S.recording.open = open;
  S.recording.live = open ? saved.recording_id : '';
  const last = S.events[S.events.length - 1];
  S.held = last && last.kind !== 'release' ? last.object : null;
  if (last && last.kind === 'path') { const o = S.objects.get(last.object); if (o) { o.demoPose = clonePose(last.poses[last.poses.length - 1]); placeGroup(o); } }
  highlight();
  if (res.mtdf) { $('mtdf').textContent = res.mtdf; window.lfdTwin.mtdf = res.mtdf; }
  window.lfdTwin.checks = [...S.checks.values()];
  window.lfdTwin.restored = { recording_id: saved.recording_id, keyframes: S.keyframes.length, open };
  status(`restored this tab's demonstration from the recording service: ${S.keyframes.length} keyframes` +
         (open ? '' : ' (planned: Plan plans it again)') + (S.held ? `; holding ${S.held}: drag it to place it` : ''), 'ok');
  if (open) checkPlaces({ quiet: true });
}

function undo() {
  if (S.drag) return;
  return queue(async () => {
    const e = S.events.pop();
    if (!e) return;
    S.keyframes.pop();
    $('keyframes').lastElementChild?.remove();
    const o = S.objects.get(e.object);
    o.demoPose = clonePose(e.before);
    placeGroup(o);
    if (e.kind === 'path') dropPathLine(e);
    S.held = e.kind === 'grab' ? null : e.object;
    S.checks.delete(S.keyframes.length);
    highlight();
    S.recording.open = false;
    await openRecording();                          // the recording again, without the last event
    checkPlaces();
    $('undo').disabled = S.events.length === 0;
    status(`undone: ${{ grab: 'pick', release: 'place', path: 'path' }[e.kind]} ${e.object}` +
           (S.held ? ` (still holding ${S.held}: drag it to place it)` : ''));
    invalidatePlan();
  }).catch((err) => status(`undo failed: ${err.message}`, 'error'));
}

function resetDemo() {
  return queue(async () => {
    await endLiveRecording();
    S.recording.open = false;
    S.recording.id = '';
    S.session.clear();
    S.checks.clear();
    for (const e of S.events) dropPathLine(e);
    S.events = [];
    S.keyframes = [];
    S.held = null;
    $('keyframes').innerHTML = '';
    for (const o of S.objects.values()) { o.demoPose = null; o.previewPose = null; placeGroup(o); }
    highlight();
    stopPreview();
    invalidatePlan();
    $('undo').disabled = true;
    status('demonstration cleared');
  });
}

function highlight() {
  for (const o of S.objects.values()) o.material.emissive?.setHex(o.id === S.held ? 0x553300 : 0x000000);
  $('held').textContent = S.held ? `holding ${S.held}` : '';
  S.dirty = true;
}

// -- mouse: grab, carry, turn, set down ----------------------------------------------------------
const raycaster = new THREE.Raycaster();
const pointer = new THREE.Vector2();

function pick(clientX, clientY) {
  scene.updateMatrixWorld(true);            // objects may have changed since the last frame
  const rect = renderer.domElement.getBoundingClientRect();
  pointer.set(((clientX - rect.left) / rect.width) * 2 - 1, -((clientY - rect.top) / rect.height) * 2 + 1);
  raycaster.setFromCamera(pointer, camera);
  const movable = [...S.objects.values()].filter((o) => o.movable).map((o) => o.group);
  const hit = raycaster.intersectObjects(movable, true).find((h) => h.object.isMesh);
  if (!hit) return null;
  let g = hit.object;
  while (g && !g.name.startsWith('object:')) g = g.parent;
  return g ? { id: g.name.slice(7), point: three2ros(hit.point) } : null;
}

function rayToPlane(clientX, clientY, z) {
  const rect = renderer.domElement.getBoundingClientRect();
  pointer.set(((clientX - rect.left) / rect.width) * 2 - 1, -((clientY - rect.top) / rect.height) * 2 + 1);
  raycaster.setFromCamera(pointer, camera);
  const origin = ros2three({ x: 0, y: 0, z });
  const up = new THREE.Vector3(0, 0, 1).applyQuaternion(world.getWorldQuaternion(new THREE.Quaternion()));
  const plane = new THREE.Plane().setFromNormalAndCoplanarPoint(up, origin);
  const out = new THREE.Vector3();
  return raycaster.ray.intersectPlane(plane, out) ? three2ros(out) : null;
}

function carryTo(o, x, y, lifted) {
  const pose = clonePose(displayedPose(o));
  pose.p.x = x;
  pose.p.y = y;
  pose.p.z = restingZ(o, pose) + (lifted ? LIFT : 0);
  o.demoPose = pose;
  placeGroup(o);
}

function turn(o, axis, degrees) {
  const pose = clonePose(displayedPose(o));
  const dq = new THREE.Quaternion().setFromAxisAngle(axis, THREE.MathUtils.degToRad(degrees));
  pose.q.premultiply(dq).normalize();
  o.demoPose = pose;
  carryTo(o, pose.p.x, pose.p.y, true);
}

const canvas = renderer.domElement;
// a press on the view takes the keyboard focus from the panel's fields: keys pressed while
// dragging act on the held box, never on the task name
canvas.addEventListener('pointerdown', (ev) => {
  if (document.activeElement && document.activeElement !== document.body) document.activeElement.blur();
}, { capture: true });

// after Plan (preview) or an execution that ended, dragging a box goes back to the
// demonstration; while the robot executes it says why not
function backToDemo(ev) {
  if (S.mode === 'demo') return true;
  if (!pick(ev.clientX, ev.clientY)) return false;            // a drag of the view: stay in the preview
  if (S.mode === 'execute' && S.exec && !S.exec.done) {
    status('the robot is executing the plan: wait until it has ended to demonstrate again', 'error');
    return false;
  }
  stopPreview();
  S.mode = 'demo';
  status(`demonstrating again: a new recording with the ${S.keyframes.length} keyframes so far ` +
         '(Reset starts from scratch)');
  return true;
}

canvas.addEventListener('pointerdown', (ev) => {
  if (ev.button !== 0 || !S.config?.can_record) return;
  if (!backToDemo(ev)) return;
  const hit = pick(ev.clientX, ev.clientY);
  if (!hit) return;
  const o = S.objects.get(hit.id);
  if (S.held && S.held !== hit.id) { status(`holding ${S.held}: set it down first (or undo)`, 'error'); return; }
  controls.enabled = false;
  canvas.setPointerCapture(ev.pointerId);
  const pose = displayedPose(o);
  S.drag = { id: hit.id, pointerId: ev.pointerId, z: hit.point.z, offset: new THREE.Vector2(pose.p.x - hit.point.x, pose.p.y - hit.point.y) };
  if (S.held !== hit.id) grab(hit.id);
  carryTo(o, pose.p.x, pose.p.y, true);
  if (S.pathMode) { S.drag.path = startPath(hit.id); samplePath(); }       // the path starts where it is lifted
  ev.preventDefault();
});

canvas.addEventListener('pointermove', (ev) => {
  if (!S.drag || ev.pointerId !== S.drag.pointerId) return;
  const at = rayToPlane(ev.clientX, ev.clientY, S.drag.z);
  if (at) carryTo(S.objects.get(S.drag.id), at.x + S.drag.offset.x, at.y + S.drag.offset.y, true);
  samplePath();
});

function endDrag(ev) {
  if (!S.drag || ev.pointerId !== S.drag.pointerId) return;
  const t0 = performance.now();
  const o = S.objects.get(S.drag.id);
  if (S.drag.path) { samplePath(); flushPath(S.drag.path.e, true); }      // the path's end, before the place
  const pose = clonePose(displayedPose(o));
  pose.q = settle(pose.q);
  o.demoPose = pose;
  carryTo(o, pose.p.x, pose.p.y, false);
  S.drag = null;
  controls.enabled = true;
  // the frame that shows the box set down waits (at most 100 ms) for its keyframe, so both
  // appear together and a slow (software) renderer does not hold up the answer
  S.releasePending = true;
  S.holdFrameUntil = t0 + 100;
  release(o.id, t0).finally(() => { S.releasePending = false; });
}
canvas.addEventListener('pointerup', endDrag);
canvas.addEventListener('pointercancel', endDrag);

canvas.addEventListener('wheel', (ev) => {
  if (!S.drag) return;
  ev.preventDefault();
  ev.stopImmediatePropagation();
  turn(S.objects.get(S.drag.id), new THREE.Vector3(0, 0, 1), -ev.deltaY * WHEEL_DEG * (ev.shiftKey ? 0.2 : 1));
  samplePath();
}, { passive: false, capture: true });

// while a box is held by the pointer every key goes to it (capture phase, before any field)
window.addEventListener('keydown', (ev) => {
  if (S.drag) {
    const o = S.objects.get(S.drag.id);
    const step = ev.shiftKey ? 1 : 15;
    const k = ev.key.toLowerCase();
    if (k === 'q') turn(o, new THREE.Vector3(0, 0, 1), step);
    else if (k === 'e') turn(o, new THREE.Vector3(0, 0, 1), -step);
    else if (k === 'r') turn(o, new THREE.Vector3(1, 0, 0), 90);
    else if (k === 'f') turn(o, new THREE.Vector3(0, 1, 0), 90);
    else if (ev.key !== 'Shift') return;
    samplePath();
    ev.preventDefault();
    ev.stopPropagation();
    return;
  }
  if (ev.target.tagName === 'INPUT' || ev.target.tagName === 'SELECT') {
    if (ev.key === 'Enter' || ev.key === 'Escape') ev.target.blur();
    return;
  }
  if ((ev.ctrlKey || ev.metaKey) && ev.key === 'z') { undo(); ev.preventDefault(); }
}, { capture: true });

// -- WebXR: a controller's select grabs, carries and turns with the hand, releases ---------------
function setupXR() {
  const tmp = new THREE.Matrix4();
  for (let i = 0; i < 2; i++) {
    const controller = renderer.xr.getController(i);
    const ray = new THREE.Line(new THREE.BufferGeometry().setFromPoints([new THREE.Vector3(), new THREE.Vector3(0, 0, -1)]),
                               new THREE.LineBasicMaterial({ color: 0x2266ff }));
    ray.scale.z = 2;
    controller.add(ray);
    scene.add(controller);
    controller.addEventListener('selectstart', () => xrSelectStart(controller, tmp));
    controller.addEventListener('selectend', () => xrSelectEnd(controller));
  }
  renderer.xr.addEventListener('sessionstart', () => { world.position.set(-0.4, 0.75, -0.5); });
  renderer.xr.addEventListener('sessionend', () => { world.position.set(0, 0, 0); });
}

function xrSelectStart(controller) {
  if (S.mode !== 'demo' || !S.config?.can_record) return;
  scene.updateMatrixWorld(true);
  raycaster.setFromXRController(controller);
  const groups = [...S.objects.values()].filter((o) => o.movable).map((o) => o.group);
  const hit = raycaster.intersectObjects(groups, true).find((h) => h.object.isMesh);
  if (!hit) return;
  let g = hit.object;
  while (g && !g.name.startsWith('object:')) g = g.parent;
  const id = g.name.slice(7);
  if (S.held && S.held !== id) return;
  if (S.held !== id) grab(id);
  controller.attach(g);                          // carried and turned with the hand
  controller.userData.carrying = id;
}

function xrSelectEnd(controller) {
  const id = controller.userData.carrying;
  if (!id) return;
  controller.userData.carrying = null;
  const o = S.objects.get(id);
  const t0 = performance.now();
  world.attach(o.group);
  const pose = { p: o.group.position.clone(), q: settle(o.group.quaternion.clone()) };
  o.demoPose = pose;
  carryTo(o, pose.p.x, pose.p.y, false);
  release(id, t0);
}

function setPathMode(on) {
  S.pathMode = Boolean(on);
  const b = $('path-mode');
  b.setAttribute('aria-pressed', String(S.pathMode));
  b.classList.toggle('on', S.pathMode);
  b.textContent = S.pathMode ? 'Path mode: on' : 'Path mode: off';
  status(S.pathMode ? 'path mode: a drag records the box\'s path (a trajectory keyframe), drawn as a line'
    : 'plain mode: a drag records where the box is picked and placed');
}

// -- planning, preview, execution ------------------------------------------------------------------
function invalidatePlan() {
  if (S.mode === 'preview') stopPreview();
  S.plan = null;
  $('plan-result').textContent = '';
  $('plan-physics').textContent = '';
  $('plan-physics').className = '';
  $('plan-start').textContent = '';
  $('execute').disabled = true;
  $('timeline').disabled = true;
  for (const li of $('keyframes').children) {
    li.classList.remove('failed');
    li.querySelector('.kf-stage').textContent = '';
    li.querySelector('.kf-message').textContent = '';
  }
  window.lfdTwin.plan = { state: 'idle' };
}

function seconds(d) { return d.secs + d.nsecs * 1e-9; }

async function plan() {
  if (S.held || S.drag) { status(`holding ${S.held}: set it down before planning`, 'error'); return; }
  if (!S.events.length) { status('demonstrate first: drag a box to a new place', 'error'); return; }
  window.lfdTwin.plan = { state: 'planning' };
  $('plan').disabled = true;
  showExecution('');
  status('planning ...');
  try {
    const mtdf = await queue(async () => {
      if (!S.recording.open) await openRecording();
      const res = await S.ros.callService('finish_recording', { recording_id: S.recording.id, abort: false });
      if (!res.success) throw new Error(res.message);
      S.recording.open = false;
      S.recording.live = '';
      return res.mtdf;
    });
    $('mtdf').textContent = mtdf;
    window.lfdTwin.mtdf = mtdf;
    const t0 = performance.now();
    // the MTDF this tab recorded goes to the planner as it is: another tab storing a task
    // of the same name meanwhile changes nothing here
    const res = await S.ros.callService(S.config.planner_service || 'compute_motion_plan_from_task',
                                        { task_description: mtdf, task_origin: originMsg(), planning_time: 20 });
    const wall = (performance.now() - t0) / 1000;
    if (res.error_code.val !== 1) {
      showFailure(res);
      return;
    }
    startPreview(res, wall);
  } catch (err) {
    window.lfdTwin.plan = { state: 'failed', message: err.message };
    status(`planning failed: ${err.message}`, 'error');
  } finally {
    $('plan').disabled = false;
  }
}

// the physics check's verdict (the planner runs it with ~physics_check): its own line beside the plan
function physicsVerdict(message, planned) {
  const el = $('plan-physics');
  const refused = /^physics check \(~physics_check\): (.*)$/.exec(message || '');
  const stands = /(physics: [^;]*)/.exec(message || '');
  const text = refused ? `physics: does not stand: ${refused[1]}` : (planned && stands ? stands[1] : '');
  el.textContent = text;
  el.className = refused ? 'failed' : (text ? 'ok' : '');
  return text || null;
}

function showFailure(res) {
  const li = [...$('keyframes').children].find((x) => Number(x.dataset.index) === res.failed_keyframe);
  if (li) {
    li.classList.add('failed');
    li.querySelector('.kf-message').textContent = res.message;
    li.scrollIntoView({ block: 'nearest' });
  }
  $('plan-result').textContent = `no plan (error code ${res.error_code.val}): ${res.message}`;
  const physics = physicsVerdict(res.message, false);
  window.lfdTwin.plan = { state: 'failed', message: res.message, failed_keyframe: res.failed_keyframe, code: res.error_code.val,
                          physics };
  status('planning failed: see the keyframe', 'error');
}

function attachLink(robot) {
  for (const name of ['tool0', 'flange', 'tcp']) if (robot.link(name)) return robot.link(name);
  return [...robot.links.values()].slice(-1)[0];
}

function linkPose(robot, link) {
  robot.root.updateMatrixWorld(true);
  const m = new THREE.Matrix4().copy(world.matrixWorld).invert().multiply(link.matrixWorld);
  return m;
}

// objects along the plan: attached at the end of each 'close' stage, let go at the end of 'release'
function buildPlayback(res) {
  const traj = res.trajectory;
  const times = traj.points.map((p) => seconds(p.time_from_start));
  const link = attachLink(S.ghost);
  const events = [];
  for (const s of res.segments) {
    if (s.stage.endsWith('close')) events.push({ point: s.last_point, kind: 'attach', id: s.object_id });
    else if (s.stage.endsWith('release')) events.push({ point: s.last_point, kind: 'detach', id: s.object_id });
  }
  events.sort((a, b) => a.point - b.point);
  const poses = new Map([...S.objects.values()].map((o) => [o.id, matrixOf(o.scenePose)]));
  const timeline = [];
  for (const e of events) {
    S.ghost.setJoints(traj.joint_names, traj.points[e.point].positions);
    const tl = linkPose(S.ghost, link);
    if (e.kind === 'attach' && poses.has(e.id)) e.rel = tl.clone().invert().multiply(poses.get(e.id));
    if (e.kind === 'detach') {
      const att = [...timeline].reverse().find((x) => x.kind === 'attach' && x.id === e.id);
      if (att) { e.pose = tl.clone().multiply(att.rel); poses.set(e.id, e.pose); }
    }
    timeline.push(e);
  }
  return { res, traj, times, duration: times[times.length - 1], link, events: timeline };
}

function stateAt(pb, index, frac) {
  const pts = pb.traj.points;
  const a = pts[index].positions;
  const b = pts[Math.min(index + 1, pts.length - 1)].positions;
  return a.map((v, i) => v + (b[i] - v) * frac);
}

function applyPlayback(pb, robot, index, frac, live = null) {
  if (live) robot.setJoints(live.names, live.positions);
  else robot.setJoints(pb.traj.joint_names, stateAt(pb, index, frac));
  const held = new Map();
  const placed = new Map();
  for (const e of pb.events) {
    if (e.point > index) break;
    if (e.kind === 'attach') held.set(e.id, e.rel);
    else { held.delete(e.id); if (e.pose) placed.set(e.id, e.pose); }
  }
  const tl = held.size ? linkPose(robot, pb.link) : null;
  for (const o of S.objects.values()) {
    if (held.has(o.id)) o.previewPose = poseOfMatrix(tl.clone().multiply(held.get(o.id)));
    else if (placed.has(o.id)) o.previewPose = poseOfMatrix(placed.get(o.id));
    else o.previewPose = clonePose(o.scenePose);
    placeGroup(o);
  }
  const seg = pb.res.segments.find((s) => index >= s.first_point && index <= s.last_point);
  const label = seg ? `keyframe ${seg.keyframe_index} (${seg.keyframe_type} ${seg.object_id}): ${seg.stage}` : '';
  $('stage').textContent = label;
  const current = seg ? `${seg.keyframe_index}:${seg.stage}` : '';
  if (current !== S.currentStage) {
    S.currentStage = current;
    for (const li of $('keyframes').children) li.classList.toggle('active', !!seg && Number(li.dataset.index) === seg.keyframe_index);
    for (const chip of $('keyframes').querySelectorAll('.chip')) chip.classList.toggle('current', chip.dataset.key === current);
  }
  return label;
}

function indexAt(pb, t) {
  let lo = 0, hi = pb.times.length - 1;
  if (t >= pb.times[hi]) return [hi, 0];
  while (hi - lo > 1) { const mid = (lo + hi) >> 1; if (pb.times[mid] <= t) lo = mid; else hi = mid; }
  const span = pb.times[hi] - pb.times[lo];
  return [lo, span > 0 ? (t - pb.times[lo]) / span : 0];
}

function startPreview(res, wall) {
  const pb = buildPlayback(res);
  S.plan = pb;
  S.preview = { t: 0, playing: true, last: performance.now() };
  // what the page shows, from now on (the frames update it; a slow renderer may not have drawn one yet)
  window.lfdTwin.preview = { t: 0, duration: pb.duration, playing: true, stage: '' };
  S.mode = 'preview';
  S.ghost.root.visible = true;
  const stages = res.segments.length;
  $('plan-result').textContent = `planned: ${pb.duration.toFixed(1)} s, ${res.trajectory.points.length} points, ` +
    `${stages} stages, in ${res.planning_seconds.toFixed(2)} s`;
  $('plan-start').textContent = res.message;              // the planner says where the plan starts
  const physics = physicsVerdict(res.message, true);
  $('timeline').disabled = false;
  $('play').disabled = false;
  $('execute').disabled = !S.config.can_execute;
  for (const li of $('keyframes').children) {
    li.classList.remove('failed');
    const names = [...new Set(res.segments.filter((x) => x.keyframe_index === Number(li.dataset.index)).map((x) => x.stage))];
    li.querySelector('.kf-stage').innerHTML = names.map((n) => `<span class="chip" data-key="${li.dataset.index}:${n}">${n}</span>`).join(' ');
  }
  S.currentStage = null;
  window.lfdTwin.plan = { state: 'ok', duration: pb.duration, points: res.trajectory.points.length,
                          planning_seconds: res.planning_seconds, wall_seconds: wall, segments: res.segments.length,
                          message: res.message, joint_names: res.trajectory.joint_names,
                          first: res.trajectory.points[0].positions, physics };
  status('plan ready: preview playing');
}

function stopPreview() {
  S.mode = 'demo';
  S.preview = null;
  window.lfdTwin.preview = { t: 0, duration: 0, playing: false, stage: '' };
  if (S.ghost) S.ghost.root.visible = false;
  for (const o of S.objects.values()) { o.previewPose = null; placeGroup(o); }
  $('stage').textContent = '';
  $('play').disabled = true;
}

function tickPreview(now) {
  const pv = S.preview;
  if (!pv || !S.plan) return;
  if (pv.playing) {
    pv.t += ((now - pv.last) / 1000) * Number($('speed').value);
    if (pv.t >= S.plan.duration) {
      pv.t = S.plan.duration;
      pv.playing = false;
      status(S.config.can_execute ? 'preview done: Execute runs it on the robot' : 'preview done');
    }
  }
  pv.last = now;
  const [i, f] = indexAt(S.plan, pv.t);
  const label = applyPlayback(S.plan, S.ghost, i, f);
  $('timeline').value = String(Math.round((pv.t / S.plan.duration) * 1000));
  $('play').textContent = pv.playing ? 'Pause' : 'Play';
  window.lfdTwin.preview = { t: pv.t, duration: S.plan.duration, playing: pv.playing, stage: label };
}

// the result of Execute at the top of the panel: the control server's own words (its
// /rosout line about the command, relayed by the node on ~control_messages)
function showExecution(text, kind = '', fraction = null) {
  const el = $('execute-result');
  el.hidden = !text;
  el.textContent = text;
  el.className = kind;
  if (fraction !== null) {                 // progress while it runs
    const bar = document.createElement('progress');
    bar.max = 1;
    bar.value = fraction;
    el.appendChild(bar);
  }
}

function controlLine(after, timeoutMs) {
  return new Promise((resolve) => {
    const t0 = performance.now();
    const look = () => {
      const line = S.controlLog.find((m) => m.seq >= after && m.msg.startsWith('joint_path_command: '));
      if (line || performance.now() - t0 > timeoutMs) resolve(line || null);
      else setTimeout(look, 20);
    };
    look();
  });
}

async function execute() {
  if (!S.plan || !S.config.can_execute) return;
  $('execute').disabled = true;
  const after = S.controlSeq;
  window.lfdTwin.execution = { state: 'sending' };
  showExecution('Execute: sending the plan to the control server ...');
  try {
    const res = await S.ros.callService('joint_path_command', { trajectory: S.plan.traj });
    if (res.code.val !== 1) {
      const line = await controlLine(after, S.config.control_messages ? 3000 : 0);
      const why = line ? line.msg.slice('joint_path_command: '.length)
        : `the control server gave no reason (code ${res.code.val}); see its log`;
      window.lfdTwin.execution = { state: 'refused', code: res.code.val, message: why };
      showExecution(`Execute refused: ${why}`, 'error');
      status('execute refused: see the top of the panel', 'error');
      $('execute').disabled = false;
      return;
    }
    S.mode = 'execute';
    S.preview = null;
    S.ghost.root.visible = false;
    S.exec = { index: 0, done: false, message: '' };
    window.lfdTwin.execution = { state: 'running', index: 0, message: '' };
    showExecution('Execute: accepted, the robot moves', 'ok');
    status('executing: the robot moves live');
    controlLine(after, 3000).then((line) => {
      if (!line || S.exec?.done) return;
      S.exec.message = line.msg.slice('joint_path_command: '.length);
      showExecution(`Execute: ${S.exec.message}`, 'ok');
    });
  } catch (err) {
    window.lfdTwin.execution = { state: 'failed', message: err.message };
    showExecution(`Execute failed: ${err.message}`, 'error');
    status(`execute failed: ${err.message}`, 'error');
    $('execute').disabled = false;
  }
}

// while executing: where along the plan the live joint states are (forward search), the
// objects follow the gripper as in the preview
function tickExecution() {
  const pb = S.plan, ex = S.exec;
  if (!pb || !ex || !S.joints.names.length) return;
  const order = pb.traj.joint_names.map((n) => S.joints.names.indexOf(n));
  if (order.some((k) => k < 0)) return;
  const q = order.map((k) => S.joints.positions[k]);
  let best = ex.index, bestD = Infinity;
  for (let i = ex.index; i < Math.min(pb.traj.points.length, ex.index + 60); i++) {
    const p = pb.traj.points[i].positions;
    let d = 0;
    for (let j = 0; j < q.length; j++) d = Math.max(d, Math.abs(p[j] - q[j]));
    if (d < bestD) { bestD = d; best = i; }
  }
  const advanced = best !== ex.index || ex.shown === undefined;
  ex.index = best;
  const label = applyPlayback(pb, S.robot, best, 0, S.joints);
  if (advanced && !ex.done) {
    ex.shown = best;
    const fraction = best / Math.max(1, pb.traj.points.length - 1);
    showExecution(`Execute: running, ${Math.round(100 * fraction)} % of the plan` + (label ? ` (${label})` : '') +
                  (ex.message ? `; ${ex.message}` : ''), 'ok', fraction);
  }
  if (best === pb.traj.points.length - 1 && bestD < 1e-3 && !ex.done) {
    ex.done = true;
    status('executed: the robot reached the end of the plan');
    showExecution('Executed: the robot reached the end of the plan' + (ex.message ? ` (${ex.message})` : ''), 'ok');
  }
  window.lfdTwin.execution = { state: ex.done ? 'done' : 'running', index: best, stage: label, message: ex.message };
}

// -- the default view: every object in the free part of the view, none hidden by the robot --------
// what the default view must show: every object (of a table or another large object its
// top, where the boxes stand) and the robot
function objectPoints() {
  const pts = [];
  for (const o of S.objects.values()) {
    const wp = worldPoints(o, displayedPose(o));
    const top = Math.max(...wp.map((p) => p.z));
    for (const p of wp) if (o.movable || p.z > top - 0.02) pts.push(ros2three(p));
  }
  scene.updateMatrixWorld(true);
  const robot = new THREE.Box3().setFromObject(S.robot.root);
  if (!robot.isEmpty()) pts.push(robot.min, robot.max);
  return pts;
}

function hiddenObjects(position) {
  scene.updateMatrixWorld(true);
  const hidden = [];
  const targets = [S.robot.root, ...[...S.objects.values()].map((o) => o.group)];
  for (const o of S.objects.values()) {
    if (!o.movable) continue;
    const c = ros2three(displayedPose(o).p);
    raycaster.set(position, c.clone().sub(position).normalize());
    const hit = raycaster.intersectObjects(targets, true).find((h) => h.object.isMesh);
    let g = hit && hit.object;
    while (g && g !== o.group) g = g.parent;
    if (!g) hidden.push(o.id);
  }
  return hidden;
}

function defaultView() {
  const pts = objectPoints();
  if (!pts.length) pts.push(ros2three({ x: 0.4, y: 0, z: 0 }), ros2three({ x: 0, y: 0, z: 0.5 }));
  const opts = { width: window.innerWidth, height: window.innerHeight, panel: window.innerWidth > 2 * PANEL ? PANEL : 0 };
  let best = null;
  search: for (const elevation of [40, 55, 28]) {
    for (const azimuth of [30, -30, 50, -50, 15, -15, 70, -70]) {
      const v = fitView(camera, pts, { ...opts, azimuth, elevation });
      const hidden = hiddenObjects(v.position);
      if (!best || hidden.length < best.hidden.length) best = { ...v, hidden, azimuth, elevation };
      if (!hidden.length) break search;
    }
  }
  camera.position.copy(best.position);
  controls.target.copy(best.target);
  controls.update();
  S.view = { azimuth: best.azimuth, elevation: best.elevation, hidden: best.hidden, auto: true };
  S.dirty = true;
}

// -- start ------------------------------------------------------------------------------------------
async function main() {
  const query = new URLSearchParams(location.search);
  S.config = await (await fetch('/config.json')).json();
  $('cell').textContent = S.config.namespace;
  $('profile').textContent = `profile ${S.config.profile}`;
  $('task-name').value = S.config.task_name;
  S.session = new Session(`${location.host}${S.config.namespace}`);
  if (query.get('fresh') === '1') S.session.clear();           // ?fresh=1: a new demonstration in this tab
  $('execute').hidden = !S.config.can_execute;
  // the robot as drawn: the display description (the vendor's visual meshes when the node
  // found them, else robot_description itself; config.display says which and why), with
  // robot_description's primitives for a mesh that cannot be loaded
  const display = S.config.display || {};
  const [urdf, primitives] = await Promise.all([
    fetch(S.config.visual_description || '/robot_description').then((r) => r.text()),
    display.vendor_meshes ? fetch('/robot_description').then((r) => r.text()) : null]);
  S.labels = new Labels($('view'));
  S.robot = new Robot(urdf, { fallback: primitives });
  S.ghost = new Robot(urdf, { opacity: 0.45, tint: 0x3d8bff, fallback: primitives });
  S.ghost.root.visible = false;
  world.add(S.robot.root, S.ghost.root);
  await Promise.all([S.robot.ready, S.ghost.ready]);
  const wsUrl = `${location.protocol === 'https:' ? 'wss' : 'ws'}://${location.host}/` +
    (query.get('token') ? `?token=${encodeURIComponent(query.get('token'))}` : '');
  S.ros = new Rosbridge(wsUrl);
  await S.ros.opened;
  $('connection').textContent = 'connected';
  $('connection').className = 'ok';
  S.ros.onClose(() => { $('connection').textContent = 'disconnected'; $('connection').className = 'error'; });
  S.ros.onStatus((m) => status(m.msg, m.level === 'error' ? 'error' : ''));
  if (S.config.control_messages) {
    S.ros.subscribe(S.config.control_messages, 'rosgraph_msgs/Log', (m) => {
      S.controlLog.push({ seq: S.controlSeq++, level: m.level, msg: m.msg, name: m.name });
      if (S.controlLog.length > 200) S.controlLog.splice(0, 100);
    });
  }
  S.ros.subscribe('joint_states', 'sensor_msgs/JointState', (m) => {
    const old = S.joints.positions;
    const moved = old.length !== m.position.length || m.position.some((v, i) => Math.abs(v - old[i]) > 1e-6);
    S.joints = { names: m.name, positions: m.position };
    if (moved) { S.robot.setJoints(m.name, m.position); S.dirty = true; }
    if (!S.viewedWithJoints && S.view && S.view.auto) { S.viewedWithJoints = true; defaultView(); }
  });
  let firstDiff;
  const diffSeen = new Promise((resolve) => { firstDiff = resolve; });
  S.ros.subscribe('monitored_planning_scene', 'moveit_msgs/PlanningScene', (m) => {
    if (S.sceneLoaded) applyWorld(m.world, m.object_colors, !m.is_diff);
    firstDiff();
  });
  try {
    const full = await S.ros.callService('get_planning_scene', { components: { components: 4 | 8 | 16 | 512 } });
    applyWorld(full.scene.world, full.scene.object_colors, true);
  } catch (err) {
    S.sceneError = `no planning scene yet (${err.message}); objects appear when the scene server publishes them`;
  }
  S.sceneLoaded = true;
  // the latched message (the last diff) is older than the scene just read: wait for it, briefly
  await Promise.race([diffSeen, new Promise((r) => setTimeout(r, 1500))]);
  defaultView();
  setupXR();
  // Enter VR sits in the panel, not over the scene (three.js's button places itself at the
  // bottom of the page; style.css puts it back in the flow)
  $('vr-slot').appendChild(VRButton.createButton(renderer));
  $('plan').disabled = !S.config.can_plan;
  $('undo').addEventListener('click', undo);
  $('path-mode').addEventListener('click', () => setPathMode(!S.pathMode));
  $('reset').addEventListener('click', resetDemo);
  $('plan').addEventListener('click', plan);
  $('execute').addEventListener('click', execute);
  $('play').addEventListener('click', () => {
    if (!S.preview) return;
    if (!S.preview.playing && S.preview.t >= S.plan.duration) S.preview.t = 0;
    S.preview.playing = !S.preview.playing;
    S.dirty = true;
  });
  $('timeline').addEventListener('input', () => {
    if (!S.plan) return;
    if (S.mode !== 'preview') { S.mode = 'preview'; S.ghost.root.visible = true; S.preview = { t: 0, playing: false, last: performance.now() }; $('play').disabled = false; }
    S.preview.t = (Number($('timeline').value) / 1000) * S.plan.duration;
    S.preview.playing = false;
    S.dirty = true;
  });
  $('back').addEventListener('click', () => { stopPreview(); S.mode = 'demo'; status('demonstration view'); });
  if (!S.config.can_record) status(`profile ${S.config.profile} may not record (no right to call the recording services)`, 'error');
  else if (S.sceneError) status(S.sceneError, 'error');
  else status('drag a box to demonstrate (wheel or Q/E turns it while held, R/F tips it)');
  if (S.config.can_record) await restore();
  await new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r)));
  window.lfdTwin.ready = true;
}

// frames are drawn when something changed (a still twin costs nothing, and events are
// handled at once); ?continuous=1 or lfdTwin.continuous = true draws every frame
let fpsFrames = 0, fpsSince = performance.now();
S.continuous = new URLSearchParams(location.search).get('continuous') === '1';
renderer.setAnimationLoop((now) => {
  now = now || performance.now();
  if (S.mode === 'preview' && S.preview && (S.preview.playing || S.dirty)) tickPreview(now);
  else if (S.mode === 'preview' && S.preview) S.preview.last = now;
  else if (S.mode === 'execute') tickExecution();
  if (!(S.dirty || S.continuous || renderer.xr.isPresenting)) return;
  if (S.releasePending && now < S.holdFrameUntil && !renderer.xr.isPresenting) return;
  S.dirty = false;
  const r0 = performance.now();
  if (S.labels && !renderer.xr.isPresenting) {
    scene.updateMatrixWorld();
    camera.updateMatrixWorld();
    S.labels.update(S.objects, camera, renderer.domElement.getBoundingClientRect());
  }
  renderer.render(scene, camera);
  S.renderMs = performance.now() - r0;
  S.frames += 1;
  fpsFrames += 1;
  if (now - fpsSince >= 1000) {
    S.fps = (fpsFrames * 1000) / (now - fpsSince);
    fpsFrames = 0;
    fpsSince = now;
    $('fps').textContent = `${S.fps.toFixed(0)} fps`;
  }
});

window.addEventListener('resize', () => { frame(); S.dirty = true; });
frame();

// for tests, the benchmark and the curious: read-only views and the projection of a point
window.lfdTwin = {
  ready: false,
  plan: { state: 'idle' },
  preview: { t: 0, duration: 0, playing: false, stage: '' },
  get keyframes() { return S.keyframes; },
  get latencies() { return S.latencies; },
  get fps() { return S.fps; },
  get continuous() { return S.continuous; },
  set continuous(v) { S.continuous = Boolean(v); },
  get frames() { return S.frames; },
  get renderMs() { return S.renderMs; },
  renderer: { gpu: GPU, software: SOFTWARE, get pixelRatio() { return renderer.getPixelRatio(); } },
  get held() { return S.held; },
  get pathMode() { return S.pathMode; },
  // the recorded paths: object, poses (ROS frame) and the drawn line's points
  paths() {
    return S.events.filter((e) => e.kind === 'path').map((e) => ({
      object: e.object, poses: e.poses.map((p) => [p.p.x, p.p.y, p.p.z]), times: e.times.slice(),
      line: e.line ? e.line.geometry.attributes.position.count : 0, drawn: !!(e.line && e.line.parent) }));
  },
  get drag() { return S.drag && { id: S.drag.id, z: S.drag.z, offset: [S.drag.offset.x, S.drag.offset.y] }; },
  get mode() { return S.mode; },
  get recording() { return { id: S.recording.id, open: S.recording.open }; },
  get view() { return S.view; },
  labels() { return S.labels ? S.labels.positions() : []; },
  // each movable object: where its centre is on screen and whether the robot or another
  // object hides it from the camera
  inView() {
    const hidden = hiddenObjects(camera.position);
    return [...S.objects.values()].map((o) => {
      const p = displayedPose(o).p;
      return { id: o.id, movable: o.movable, ...window.lfdTwin.project(p.x, p.y, p.z), hidden: hidden.includes(o.id) };
    });
  },
  robotMeshes() { return S.robot ? { ...S.robot.meshStats(), display: S.config.display } : null; },
  // where a link of the drawn robot is, in the ROS frame (base_link)
  linkPosition(name) {
    const link = S.robot && S.robot.link(name);
    if (!link) return null;
    const m = linkPose(S.robot, link);
    return [m.elements[12], m.elements[13], m.elements[14]];
  },
  // what is drawn for a link, without its child links: meshes, their triangles and vertices,
  // the box around the vertices in the ROS frame (base_link), and any lights or cameras
  linkVisuals(name) {
    const link = S.robot && S.robot.link(name);
    if (!link) return null;
    S.robot.root.updateMatrixWorld(true);
    const toRos = new THREE.Matrix4().copy(world.matrixWorld).invert();
    const others = new Set([...S.robot.links.values()].filter((l) => l !== link));
    const out = { meshes: 0, triangles: 0, vertices: 0, lights: 0, cameras: 0, box: null };
    const box = new THREE.Box3();
    const v = new THREE.Vector3();
    const visit = (o) => {
      if (others.has(o)) return;                     // a child link: its own visuals
      if (o.isLight) out.lights += 1;
      if (o.isCamera) out.cameras += 1;
      if (o.isMesh && o.geometry && o.geometry.attributes.position) {
        const pos = o.geometry.attributes.position;
        const m = new THREE.Matrix4().multiplyMatrices(toRos, o.matrixWorld);
        out.meshes += 1;
        out.vertices += pos.count;
        out.triangles += (o.geometry.index ? o.geometry.index.count : pos.count) / 3;
        for (let i = 0; i < pos.count; i++) box.expandByPoint(v.fromBufferAttribute(pos, i).applyMatrix4(m));
      }
      for (const c of o.children) visit(c);
    };
    visit(link);
    if (!box.isEmpty()) out.box = [box.min.toArray(), box.max.toArray()];
    return out;
  },
  // the lights of the whole scene (the page's own: a hemisphere light and the sun)
  lights() { const out = []; scene.traverse((o) => { if (o.isLight) out.push(o.type); }); return out; },
  objects() { return [...S.objects.values()].map((o) => ({ id: o.id, movable: o.movable })); },
  pose(id) {
    const o = S.objects.get(id);
    if (!o) return null;
    const p = displayedPose(o);
    return { position: [p.p.x, p.p.y, p.p.z], orientation: [p.q.x, p.q.y, p.q.z, p.q.w] };
  },
  // a WebXR controller (tests point it with a pose in the ROS frame and dispatch its
  // selectstart / selectend events as a headset would)
  xrController(i, position, target) {
    const c = renderer.xr.getController(i);
    if (position) {
      const p = ros2three({ x: position[0], y: position[1], z: position[2] });
      const t = ros2three({ x: target[0], y: target[1], z: target[2] });
      const q = new THREE.Quaternion().setFromUnitVectors(new THREE.Vector3(0, 0, -1), t.clone().sub(p).normalize());
      c.matrix.compose(p, q, new THREE.Vector3(1, 1, 1));     // XR controllers take their matrix as it is
      c.matrix.decompose(c.position, c.quaternion, c.scale);
      c.updateMatrixWorld(true);
    }
    return c;
  },
  project(x, y, z) {
    scene.updateMatrixWorld(true);
    const v = ros2three({ x, y, z }).project(camera);
    const rect = renderer.domElement.getBoundingClientRect();
    return { x: rect.left + ((v.x + 1) / 2) * rect.width, y: rect.top + ((1 - v.y) / 2) * rect.height };
  },
  error: null,
};

main().catch((err) => {
  window.lfdTwin.error = String(err && err.message || err);
  status(`start failed: ${window.lfdTwin.error}`, 'error');
  console.error(err);
});
