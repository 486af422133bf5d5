"""Replay a recorder event log (lfd_bridge.event_log, one JSON event per line) into an
MTDF task, as the bridge's recorder would have written it.

    python -m lfd_bridge.replay EVENTS.jsonl                 # MTDF to stdout
    python -m lfd_bridge.replay EVENTS.jsonl -o task.mtdf.yaml
    python -m lfd_bridge.replay - --library ~/.ros/lfd_tasks --name stack --overwrite
    rosrun lfd_bridge replay_events EVENTS.jsonl

Exit status 0 on success; 1 with "replay: line N: <reason>" on stderr when an event is
refused (a release of an object never grabbed, a grab while holding, the log ends while an
object is held ...); 2 for usage errors.
"""
import argparse
import sys

from .event_log import EventLogError
from .recorder import replay
from .task_library import LibraryError, TaskLibrary, write_atomic


def main(argv=None):
    ap = argparse.ArgumentParser(prog="replay_events", description=__doc__.split("\n\n")[0])
    ap.add_argument("log", help="event log file (JSON lines), - for stdin")
    ap.add_argument("-o", "--output", help="write the MTDF here (atomically) instead of stdout")
    ap.add_argument("--name", help="task name (default: the start event's task_name)")
    ap.add_argument("--library", help="store the task (and the log) in this task library folder")
    ap.add_argument("--overwrite", action="store_true", help="replace an existing file or library task")
    args = ap.parse_args(argv)
    try:
        text = sys.stdin.read() if args.log == "-" else open(args.log, encoding="utf-8").read()
    except OSError as exc:
        print(f"replay: {exc}", file=sys.stderr)
        return 2
    try:
        rec, mtdf_text = replay(text, args.name)
    except EventLogError as exc:
        print(f"replay: {exc}", file=sys.stderr)
        return 1
    summary = f"'{rec.task_name}': {len(rec.keyframes)} keyframes, objects {', '.join(rec.objects)}"
    try:
        if args.library:
            path = TaskLibrary(args.library).save(rec.task_name, mtdf_text, text, overwrite=args.overwrite)
            print(f"replay: {summary} -> {path}", file=sys.stderr)
        if args.output:
            write_atomic(args.output, mtdf_text, overwrite=args.overwrite)
            print(f"replay: {summary} -> {args.output}", file=sys.stderr)
    except FileExistsError:
        print(f"replay: {args.output} exists (use --overwrite)", file=sys.stderr)
        return 1
    except (LibraryError, OSError) as exc:
        print(f"replay: {exc}", file=sys.stderr)
        return 1
    if not args.output and not args.library:
        sys.stdout.write(mtdf_text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
