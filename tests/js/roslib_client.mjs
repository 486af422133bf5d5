// A roslibjs client in node.js for tests/test_rosapi.py: argv[2] is the roslib entry file
// (1.x src/RosLibNode.js or 2.x dist/RosLib.js), argv[3] the WebSocket URL, argv[4] the
// namespace. Prints one JSON object with what each call answered (or its error).
import { pathToFileURL } from 'node:url';

const [entry, url, ns] = process.argv.slice(2);
const mod = await import(pathToFileURL(entry).href);
const ROSLIB = mod.Ros ? mod : mod.default;
const out = {};
const timer = setTimeout(() => { out.timeout = true; finish(); }, 20000);

function finish() {
  clearTimeout(timer);
  process.stdout.write(JSON.stringify(out) + '\n');
  process.exit(0);
}

function step(name, run) {
  return new Promise((resolve) => {
    run((value) => { out[name] = { ok: value }; resolve(); },
        (error) => { out[name] = { error: String(error) }; resolve(); });
  });
}

const ros = new ROSLIB.Ros({ url });
ros.on('error', (e) => { out.connection_error = String(e && e.message || e); finish(); });
ros.on('connection', async () => {
  await step('topics', (ok, err) => ros.getTopics(ok, err));
  await step('services', (ok, err) => ros.getServices(ok, err));
  await step('topic_type', (ok, err) => ros.getTopicType(`${ns}/joint_states`, ok, err));
  await step('service_type', (ok, err) => ros.getServiceType(`${ns}/get_robot_info`, ok, err));
  await step('params', (ok, err) => ros.getParams(ok, err));
  await step('robot_description', (ok, err) =>
    new ROSLIB.Param({ ros, name: `${ns}/robot_description` }).get(ok, err));
  await step('token', (ok, err) => new ROSLIB.Param({ ros, name: '/rb_compat_token/token' }).get(ok, err));
  await step('set_param', (ok, err) => new ROSLIB.Param({ ros, name: '/x' }).set(1, ok, err));
  await step('message_details', (ok, err) => ros.getMessageDetails('sensor_msgs/JointState', ok, err));
  await step('robot_info', (ok, err) => new ROSLIB.Service({ ros, name: `${ns}/get_robot_info`,
    serviceType: 'industrial_msgs/GetRobotInfo' }).callService({}, ok, err));
  await step('joint_states', (ok, err) => {
    const t = new ROSLIB.Topic({ ros, name: `${ns}/joint_states`, messageType: 'sensor_msgs/JointState' });
    t.subscribe((m) => { t.unsubscribe(); ok(m.name.length); });
  });
  ros.close();
  finish();
});
