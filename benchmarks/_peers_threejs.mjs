// three.js rows of benchmarks/peers.py: reads the curves as JSON on stdin, writes results on
// stdout. Each polynomial curve is a THREE.Curve whose getPoint(t) evaluates its pieces (power
// basis, Horner) — what a three.js user writes for a curve three.js does not have; the circle
// is THREE.ArcCurve. Timed: a fresh curve object, arcLengthDivisions set, getSpacedPoints(n-1)
// (its length table is built inside). The parameters t of the points (getUtoTmapping, what
// getPointAt uses) are returned for the spacing error; they are not timed.
//
//   echo '{"curves": [...], "n": 1001, "divisions": [200], "repeat": 5}' | node _peers_threejs.mjs
import { readFileSync } from "node:fs";
import * as THREE from "three";

class PiecewisePolynomialCurve extends THREE.Curve {
  constructor(edges, coef, dim) {
    super();
    this.edges = edges; // (P + 1)
    this.coef = coef; // (P, d + 1, D), lowest power first, local x in [0, 1]
    this.dim = dim;
  }

  getPoint(t, target = this.dim === 3 ? new THREE.Vector3() : new THREE.Vector2()) {
    const e = this.edges;
    let lo = 0;
    let hi = e.length - 2;
    while (lo < hi) {
      const mid = (lo + hi + 1) >> 1;
      if (e[mid] <= t) lo = mid;
      else hi = mid - 1;
    }
    const x = Math.min(Math.max((t - e[lo]) / (e[lo + 1] - e[lo]), 0), 1);
    const c = this.coef[lo];
    const out = [0, 0, 0];
    for (let j = 0; j < this.dim; j++) {
      let acc = 0;
      for (let k = c.length - 1; k >= 0; k--) acc = acc * x + c[k][j];
      out[j] = acc;
    }
    return this.dim === 3 ? target.set(out[0], out[1], out[2]) : target.set(out[0], out[1]);
  }
}

function makeCurve(spec) {
  if (spec.circle !== undefined) {
    return new THREE.ArcCurve(0, 0, spec.circle, 0, 2 * Math.PI, false);
  }
  return new PiecewisePolynomialCurve(spec.edges, spec.coef, spec.dim);
}

function median(values) {
  const v = [...values].sort((a, b) => a - b);
  const m = v.length >> 1;
  return v.length % 2 ? v[m] : 0.5 * (v[m - 1] + v[m]);
}

const input = JSON.parse(readFileSync(0, "utf8"));
// milliseconds: wall time, or this process's CPU time (user + system)
const clock =
  input.clock === "cpu"
    ? () => {
        const u = process.cpuUsage();
        return (u.user + u.system) / 1000;
      }
    : () => performance.now();
const n = input.n;
const results = [];
for (const divisions of input.divisions) {
  for (const spec of input.curves) {
    const once = () => {
      const curve = makeCurve(spec);
      curve.arcLengthDivisions = divisions;
      return curve.getSpacedPoints(n - 1);
    };
    // JIT warm-up: 20 calls, or 300 ms, whichever comes first
    const warmStart = performance.now();
    for (let i = 0; i < 20 && performance.now() - warmStart < 300; i++) once();
    const times = [];
    for (let r = 0; r < input.repeat; r++) {
      const start = clock();
      once();
      times.push(clock() - start);
    }
    const curve = makeCurve(spec);
    curve.arcLengthDivisions = divisions;
    const t = [];
    for (let k = 0; k < n; k++) t.push(curve.getUtoTmapping(k / (n - 1)));
    results.push({ name: spec.name, divisions, ms: median(times), length: curve.getLength(), t });
  }
}
process.stdout.write(JSON.stringify({ results, version: `r${THREE.REVISION}`, node: process.version }));
