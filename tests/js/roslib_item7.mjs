// A roslibjs client in node.js for tests/test_rosbridge_clients.py (issue 21, item 7):
//   node roslib_item7.mjs ENTRY URL advertise TOPIC TYPE
//     advertises TOPIC with TYPE (not its publishers' type) and publishes one message of TYPE;
//     once the endpoint has answered both with a status message, asks it for the topic's
//     type (rosapi) and prints one JSON line: the status messages by operation id, the
//     advertise's id, the type, and whether the connection is still open
//   node roslib_item7.mjs ENTRY URL serve SERVICE TYPE close|hang
//     provides SERVICE; at the first request prints {"request": ...} and then either closes
//     the connection without answering (close) or hangs without answering until killed (hang)
// ENTRY is the roslib entry file (1.x src/RosLibNode.js or 2.x dist/RosLib.js).
import { pathToFileURL } from 'node:url';

const [entry, url, mode, name, type, how] = process.argv.slice(2);
const mod = await import(pathToFileURL(entry).href);
const ROSLIB = mod.Ros ? mod : mod.default;
const out = {};
const say = (obj) => process.stdout.write(JSON.stringify(obj) + '\n');    // synchronous on Linux pipes
const timer = setTimeout(() => { out.timeout = true; say(out); process.exit(0); }, 20000);

const ros = new ROSLIB.Ros({ url });
ros.on('error', (e) => { out.connection_error = String(e && e.message || e); say(out); process.exit(0); });
ros.on('close', () => { out.closed = true; });
// every status message the endpoint sends, by the id of the operation it answers (roslibjs
// emits them as 'status:<id>' events: 1.x on EventEmitter2, 2.x on eventemitter3)
out.statuses = {};
const emit = ros.emit.bind(ros);
ros.emit = (event, ...args) => {
  if (typeof event === 'string' && event.startsWith('status:')) {
    const m = args[0];
    out.statuses[m.id] = { level: m.level, msg: m.msg, id: m.id };
  }
  return emit(event, ...args);
};

ros.on('connection', () => {
  if (mode === 'advertise') {
    const topic = new ROSLIB.Topic({ ros, name, messageType: type });
    topic.advertise();
    topic.publish({ data: 'not the topic type' });
    out.advertise_id = topic.advertiseId;
    const ready = () => Object.keys(out.statuses).some((i) => i === topic.advertiseId) &&
      Object.keys(out.statuses).some((i) => i.startsWith(`publish:${name}:`));
    const poll = setInterval(() => {
      if (!ready()) return;
      clearInterval(poll);
      ros.getTopicType(name, (t) => {
        out.topic_type = t;
        out.open = !out.closed;
        clearTimeout(timer);
        say(out);
        ros.close();
        setTimeout(() => process.exit(0), 200).unref();
      }, (err) => { out.topic_type_error = String(err); say(out); process.exit(0); });
    }, 10);
  } else if (mode === 'serve') {
    const service = new ROSLIB.Service({ ros, name, serviceType: type });
    service.advertise((request) => {
      say({ request });
      if (how === 'hang') {
        Atomics.wait(new Int32Array(new SharedArrayBuffer(4)), 0, 0);   // blocks, no CPU, until killed
      }
      ros.close();                  // a close frame; the response below is never sent
      setTimeout(() => process.exit(0), 500).unref();
      return true;
    });
    say({ advertised: name });
  }
});
