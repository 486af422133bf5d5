// This tab's demonstration, remembered across a reload: the id of its recording on the
// recording service (which holds the demonstration itself) and the task name. Kept in
// sessionStorage, so each tab has its own and a new tab starts afresh.
export class Session {
  constructor(scope) {
    this.key = `lfd-twin:${scope}`;
  }

  load() {
    try { return JSON.parse(sessionStorage.getItem(this.key) || 'null'); } catch (e) { return null; }
  }

  save(values) {
    try { sessionStorage.setItem(this.key, JSON.stringify({ ...values, saved: Date.now() })); } catch (e) { /* private mode */ }
  }

  clear() {
    try { sessionStorage.removeItem(this.key); } catch (e) { /* private mode */ }
  }
}
