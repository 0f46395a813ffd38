// The event list of the AMB rotor-drop bench, for the layout's table (docs/foxglove).
//
// Input: /amb/events (std_msgs/String, JSON {"t": s, "kind": ..., "cb": "left"/"right"/null,
// "detail": ...}; README, topic table). Output: the events seen so far, in sim-time order, once
// each (the live view sends the kept events again to a late subscriber; a bag played twice
// repeats them): every milestone (the session's start, each power cut and restore) however many
// events came since, and the latest MAX_EVENTS of the others (a drop makes ~1,000 contact, slip
// and stick events). A row left out is forgotten: sent again (a replay, a bag seeked back) it is
// older than the rows kept and stays out.
import type { Input } from "./types";

type EventRow = { t_s: number; kind: string; cb: string; detail: string };

type Output = { count: number; last_kind: string; events: EventRow[] };

export const inputs = ["/amb/events"];
export const output = "/foxglove_script/amb_event_list";

const MAX_EVENTS = 500; // rows of the other events, the latest ones
const MAX_MILESTONES = 1000; // start / power_cut / restore rows (each fail-restore cycle adds two)
const MILESTONES = new Set(["start", "power_cut", "restore"]);
let rows: EventRow[] = [];
const seen = new Set<string>(); // the keys of `rows`

function key(row: EventRow): string {
  return `${row.t_s}|${row.kind}|${row.cb}|${row.detail}`;
}

// Drop the oldest rows of one group (milestones or the others) beyond its bound.
function trim(milestones: boolean, bound: number): void {
  let excess = rows.filter((r) => MILESTONES.has(r.kind) === milestones).length - bound;
  if (excess <= 0) {
    return;
  }
  rows = rows.filter((r) => {
    if (excess > 0 && MILESTONES.has(r.kind) === milestones) {
      excess--;
      seen.delete(key(r));
      return false;
    }
    return true;
  });
}

export default function script(event: Input<"/amb/events">): Output | undefined {
  let parsed: { t?: number; kind?: string; cb?: string | null; detail?: string };
  try {
    parsed = JSON.parse(event.message.data);
  } catch (_err) {
    return undefined;
  }
  const row: EventRow = {
    t_s: Number(parsed.t),
    kind: String(parsed.kind ?? "?"),
    cb: parsed.cb ?? "",
    detail: String(parsed.detail ?? ""),
  };
  if (!seen.has(key(row))) {
    seen.add(key(row));
    rows.push(row);
    rows.sort((a, b) => a.t_s - b.t_s);
    trim(false, MAX_EVENTS);
    trim(true, MAX_MILESTONES);
  }
  return { count: rows.length, last_kind: row.kind, events: rows };
}
