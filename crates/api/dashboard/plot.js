// A small SVG plotting library for the dashboard (overtop's own, no dependency): scatter and
// line series on linear axes with ticks, axis titles, a legend, error bars and a shaded band.
"use strict";

const Plot = (() => {
  const NS = "http://www.w3.org/2000/svg";

  function el(tag, attrs, text) {
    const e = document.createElementNS(NS, tag);
    for (const [k, v] of Object.entries(attrs || {})) e.setAttribute(k, v);
    if (text !== undefined) e.textContent = text;
    return e;
  }

  // Round tick positions covering [lo, hi], about `count` of them.
  function ticks(lo, hi, count) {
    if (!(hi > lo)) return [lo];
    const raw = (hi - lo) / count;
    const p = Math.pow(10, Math.floor(Math.log10(raw)));
    const step = [1, 2, 2.5, 5, 10].map((m) => m * p).find((s) => s >= raw) || 10 * p;
    const out = [];
    for (let t = Math.ceil(lo / step - 1e-9) * step; t <= hi + step * 1e-9; t += step) {
      out.push(Math.abs(t) < step * 1e-9 ? 0 : t);
    }
    return out;
  }

  function format(v) {
    if (v === 0) return "0";
    const a = Math.abs(v);
    if (a >= 1e4 || a < 1e-3) return v.toExponential(1);
    return String(Number(v.toPrecision(3)));
  }

  // The range of the values, widened by 5 % each side (a single value gets a unit-wide range).
  function extent(values, includeZero) {
    let lo = Math.min(...values);
    let hi = Math.max(...values);
    if (includeZero) { lo = Math.min(lo, 0); hi = Math.max(hi, 0); }
    if (!isFinite(lo) || !isFinite(hi)) return [0, 1];
    if (hi === lo) {
      if (includeZero && lo === 0) return [0, 1];
      const d = Math.abs(lo) * 0.1 || 1;
      return [lo - d, hi + d];
    }
    const pad = (hi - lo) * 0.05;
    return [includeZero && lo === 0 ? 0 : lo - pad, hi + pad];
  }

  const PALETTE = ["#1f6fb2", "#d9622b", "#2a9d4b", "#b8326f", "#7a5bc2", "#9c7a12", "#17a2b8", "#555"];

  // opts: {title, xLabel, yLabel, width, height, yFromZero,
  //        series: [{label, colour, line, points: [{x, y, lo, hi, id, title}]}],
  //        band: {y, label}}
  function chart(opts) {
    const w = opts.width || 640, h = opts.height || 400;
    const left = 78, right = 16, top = 34, bottom = 52;
    const all = opts.series.flatMap((s) => s.points);
    const xs = all.map((p) => p.x);
    const ys = all.flatMap((p) => [p.y, p.lo, p.hi]).filter((v) => v !== undefined && v !== null);
    if (opts.band) ys.push(opts.band.y);
    const [x0, x1] = extent(xs.length ? xs : [0, 1], false);
    const [y0, y1] = extent(ys.length ? ys : [0, 1], !!opts.yFromZero);
    const px = (x) => left + ((x - x0) / (x1 - x0)) * (w - left - right);
    const py = (y) => h - bottom - ((y - y0) / (y1 - y0)) * (h - top - bottom);
    const svg = el("svg", { class: "plot", width: w, height: h, viewBox: `0 0 ${w} ${h}`, role: "img" });
    svg.appendChild(el("title", {}, opts.title || ""));
    if (opts.title) svg.appendChild(el("text", { x: left, y: 20, "font-weight": "bold" }, opts.title));
    if (opts.band && opts.band.y > y0) {
      const yb = Math.min(opts.band.y, y1);
      svg.appendChild(el("rect", { class: "band", x: left, y: py(yb), width: w - left - right, height: py(Math.max(y0, 0)) - py(yb) }));
      svg.appendChild(el("text", { class: "band-label", x: left + 6, y: Math.max(py(yb) + 14, top + 14), "font-size": 11 }, opts.band.label));
    }
    for (const t of ticks(x0, x1, 6)) {
      svg.appendChild(el("line", { class: "grid", x1: px(t), x2: px(t), y1: top, y2: h - bottom }));
      svg.appendChild(el("text", { class: "tick", x: px(t), y: h - bottom + 16, "text-anchor": "middle" }, format(t)));
    }
    for (const t of ticks(y0, y1, 6)) {
      svg.appendChild(el("line", { class: "grid", x1: left, x2: w - right, y1: py(t), y2: py(t) }));
      svg.appendChild(el("text", { class: "tick", x: left - 6, y: py(t) + 4, "text-anchor": "end" }, format(t)));
    }
    svg.appendChild(el("line", { class: "axis", x1: left, x2: w - right, y1: h - bottom, y2: h - bottom }));
    svg.appendChild(el("line", { class: "axis", x1: left, x2: left, y1: top, y2: h - bottom }));
    svg.appendChild(el("text", { class: "axis-title", x: (left + w - right) / 2, y: h - 12, "text-anchor": "middle" }, opts.xLabel || ""));
    svg.appendChild(el("text", { class: "axis-title", x: 16, y: (top + h - bottom) / 2, "text-anchor": "middle",
      transform: `rotate(-90 16 ${(top + h - bottom) / 2})` }, opts.yLabel || ""));
    opts.series.forEach((s, k) => {
      const colour = s.colour || PALETTE[k % PALETTE.length];
      if (s.line) {
        const d = s.points.map((p) => `${px(p.x).toFixed(1)},${py(p.y).toFixed(1)}`).join(" ");
        svg.appendChild(el("polyline", { class: "line", points: d, fill: "none", stroke: colour, "stroke-width": 1.5 }));
        return;
      }
      for (const p of s.points) {
        if (p.lo !== undefined && p.lo !== null && p.hi !== undefined && p.hi !== null) {
          svg.appendChild(el("line", { class: "errorbar", x1: px(p.x), x2: px(p.x), y1: py(p.lo), y2: py(p.hi), stroke: colour }));
        }
        const c = el("circle", { class: "mark", cx: px(p.x), cy: py(p.y), r: 4.5, fill: colour, "fill-opacity": 0.85 });
        if (p.id !== undefined) c.setAttribute("data-job", p.id);
        if (p.point !== undefined) c.setAttribute("data-point", p.point);
        c.appendChild(el("title", {}, p.title || `${format(p.x)}, ${format(p.y)}`));
        svg.appendChild(c);
      }
    });
    const labelled = opts.series.filter((s) => s.label);
    // About 7 px a character at 12 px: the legend sits inside the right edge.
    const widest = Math.max(0, ...labelled.map((s) => s.label.length));
    labelled.forEach((s, k) => {
      const colour = s.colour || PALETTE[opts.series.indexOf(s) % PALETTE.length];
      const y = top + 8 + k * 16;
      const x = Math.max(left + 10, w - right - 30 - widest * 7);
      if (s.line) svg.appendChild(el("line", { x1: x, x2: x + 16, y1: y, y2: y, stroke: colour, "stroke-width": 2 }));
      else svg.appendChild(el("circle", { cx: x + 8, cy: y, r: 4.5, fill: colour }));
      svg.appendChild(el("text", { class: "legend", x: x + 22, y: y + 4 }, s.label));
    });
    return svg;
  }

  return { chart, ticks, format, PALETTE };
})();
