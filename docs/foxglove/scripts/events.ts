// The event list of the AMB rotor-drop bench, for the layout's table (docs/foxglove).
//
// Input: /amb/events (std_msgs/String, JSON {"t": s, "kind": ..., "cb": "left"/"right"/null,
// "detail": ...}; README, topic table). Output: every event seen so far, in sim-time order, once
// each (the live view sends the kept events again to a late subscriber; a bag played twice
// repeats them), at most 500.
import { Input } from "./types";

type EventRow = { t_s: number; kind: string; cb: string; detail: string };

type Output = { count: number; last_kind: string; events: EventRow[] };

export const inputs = ["/amb/events"];
export const output = "/foxglove_script/amb_event_list";

const MAX_EVENTS = 500;
let rows: EventRow[] = [];
const seen = new Set<string>();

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
  const key = `${row.t_s}|${row.kind}|${row.cb}|${row.detail}`;
  if (!seen.has(key)) {
    seen.add(key);
    rows.push(row);
    rows.sort((a, b) => a.t_s - b.t_s);
    if (rows.length > MAX_EVENTS) {
      rows = rows.slice(rows.length - MAX_EVENTS);
    }
  }
  return { count: rows.length, last_kind: row.kind, events: rows };
}
