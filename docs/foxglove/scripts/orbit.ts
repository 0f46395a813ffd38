// Journal orbits of the AMB rotor-drop bench, for the layout's two XY plots (docs/foxglove).
//
// Input: /amb/truth/signals, the plant's truth batches (rows = control samples, columns named in
// layout.dim[1].label: "t", "left_journal_x", ...; SI units). A bag holds every sample; the live
// view (foxglove_bridge) every 10th.
// Output: the journal centre at each catcher-bearing plane over the last `orbit_window_ms` of sim
// time (um, one point per 0.1 ms at most), and the rotor / inner-race clearance circle of radius
// `clearance_um` (the layout variables; the bench's value comes from paper.yaml, R_b - R_r,
// eq. 11 of the paper). Seeking back in a bag starts the trace again.
import type { Input } from "./types";

type GlobalVariables = { clearance_um: number; orbit_window_ms: number };

type Output = {
  t_s: number;
  left_x_um: number[];
  left_y_um: number[];
  right_x_um: number[];
  right_y_um: number[];
  circle_x_um: number[];
  circle_y_um: number[];
};

export const inputs = ["/amb/truth/signals"];
export const output = "/foxglove_script/amb_orbit";

const MIN_STEP_S = 0.99e-4; // keep a row at most every ~0.1 ms of sim time
const MAX_POINTS = 4000; // per catcher bearing
const CIRCLE_POINTS = 181;

let columns = "";
let col = { t: -1, lx: -1, ly: -1, rx: -1, ry: -1 };
let ts: number[] = [];
let lx: number[] = [];
let ly: number[] = [];
let rx: number[] = [];
let ry: number[] = [];
let lastT = -Infinity;
let circleRadius = NaN;
let circleX: number[] = [];
let circleY: number[] = [];

function circle(radius: number): void {
  if (radius === circleRadius) {
    return;
  }
  circleRadius = radius;
  circleX = [];
  circleY = [];
  for (let i = 0; i < CIRCLE_POINTS; i++) {
    const a = (2 * Math.PI * i) / (CIRCLE_POINTS - 1);
    circleX.push(radius * Math.cos(a));
    circleY.push(radius * Math.sin(a));
  }
}

function restart(): void {
  ts = [];
  lx = [];
  ly = [];
  rx = [];
  ry = [];
  lastT = -Infinity;
}

export default function script(
  event: Input<"/amb/truth/signals">,
  globalVars: GlobalVariables,
): Output | undefined {
  const layout = event.message.layout;
  const dims = layout.dim;
  if (dims.length < 2 || dims[0].label !== "samples") {
    return undefined;
  }
  if (dims[1].label !== columns) {
    columns = dims[1].label;
    const names = columns.split(",");
    col = {
      t: names.indexOf("t"),
      lx: names.indexOf("left_journal_x"),
      ly: names.indexOf("left_journal_y"),
      rx: names.indexOf("right_journal_x"),
      ry: names.indexOf("right_journal_y"),
    };
  }
  if (col.t < 0 || col.lx < 0 || col.ly < 0 || col.rx < 0 || col.ry < 0) {
    return undefined;
  }
  const data = event.message.data;
  const rows = dims[0].size;
  const width = dims[1].size;
  for (let r = 0; r < rows; r++) {
    const base = layout.data_offset + r * width;
    const t = data[base + col.t];
    if (t < lastT) {
      restart();
    }
    if (t - lastT < MIN_STEP_S) {
      continue;
    }
    lastT = t;
    ts.push(t);
    lx.push(data[base + col.lx] * 1e6);
    ly.push(data[base + col.ly] * 1e6);
    rx.push(data[base + col.rx] * 1e6);
    ry.push(data[base + col.ry] * 1e6);
  }
  const windowS = (globalVars.orbit_window_ms > 0 ? globalVars.orbit_window_ms : 20) * 1e-3;
  let first = 0;
  while (first < ts.length && (ts[first] < lastT - windowS || ts.length - first > MAX_POINTS)) {
    first++;
  }
  if (first > 0) {
    ts = ts.slice(first);
    lx = lx.slice(first);
    ly = ly.slice(first);
    rx = rx.slice(first);
    ry = ry.slice(first);
  }
  circle(globalVars.clearance_um > 0 ? globalVars.clearance_um : 125);
  return {
    t_s: lastT,
    left_x_um: lx,
    left_y_um: ly,
    right_x_um: rx,
    right_y_um: ry,
    circle_x_um: circleX,
    circle_y_um: circleY,
  };
}
