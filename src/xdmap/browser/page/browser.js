// XD-MAP frame browser: reads XDMAP_INDEX (index.js); tiles/ and frames/ are loaded per frame.
// Offline by design: images and script tags load from file://, where fetch() would be refused.
"use strict";

const IDX = XDMAP_INDEX;
const [H, W] = IDX.shape;
const STRETCH = Math.max(1, Math.round(W / H / 8));  // rows drawn taller: a range image is wide and short
const state = { k: 0, shown: 0, visible: new Set(["range", "xdmap", "camera"].filter(l => IDX.layers.includes(l))) };
const cache = new Map();    // frame -> Promise of its decoded arrays
const waiting = new Map();  // frame -> resolve of a frame script being loaded
const el = id => document.getElementById(id);

const XDMAP = {
  frameData(frame, b64) {
    const resolve = waiting.get(frame);
    if (resolve) { waiting.delete(frame); resolve(b64); }
  },
};
window.XDMAP = XDMAP;

async function inflate(b64) {
  const bytes = Uint8Array.from(atob(b64), c => c.charCodeAt(0));
  const stream = new Blob([bytes]).stream().pipeThrough(new DecompressionStream("deflate"));
  return new Response(stream).arrayBuffer();
}

const TYPES = { u4: Uint32Array, i4: Int32Array, u2: Uint16Array, i2: Int16Array, u1: Uint8Array };

function frameArrays(entry) {
  if (!cache.has(entry.frame)) {
    const loaded = new Promise((resolve, reject) => {
      waiting.set(entry.frame, resolve);
      const script = document.createElement("script");
      script.src = `frames/${String(entry.frame).padStart(6, "0")}.js`;
      script.onerror = () => reject(new Error(`frame ${entry.frame}: ${script.src} did not load`));
      document.head.appendChild(script);
    }).then(inflate).then(buffer => {
      const arrays = {};
      for (const [name, dtype, offset, length] of entry.arrays) {
        arrays[name] = new TYPES[dtype](buffer, offset, length);
      }
      return arrays;
    });
    cache.set(entry.frame, loaded);
  }
  return cache.get(entry.frame);
}

function tileUrl(frame, layer) {
  return `tiles/${String(frame).padStart(6, "0")}/${layer}.png`;
}

function className(c) {
  const info = IDX.classes[String(c)];
  return c === 255 ? "-" : (info ? info.name : String(c));
}

function rgb(colour) { return `rgb(${colour[0]},${colour[1]},${colour[2]})`; }

function buildControls() {
  const box = el("layer-controls");
  for (const layer of IDX.layers) {
    const label = document.createElement("label");
    const input = document.createElement("input");
    input.type = "checkbox";
    input.id = `layer-${layer}`;
    input.checked = state.visible.has(layer);
    input.addEventListener("change", () => {
      if (input.checked) state.visible.add(layer); else state.visible.delete(layer);
      show(state.k);
    });
    label.append(input, " " + IDX.titles[layer]);
    box.appendChild(label);
    const img = document.createElement("img");
    img.id = `tile-${layer}`;
    img.alt = layer;
    el("stack").appendChild(img);
  }
  const slider = el("slider");
  slider.max = String(IDX.frames.length - 1);
  slider.addEventListener("input", () => show(Number(slider.value)));
  el("prev").addEventListener("click", () => show(state.k - 1));
  el("next").addEventListener("click", () => show(state.k + 1));
  document.addEventListener("keydown", event => {
    if (event.key === "ArrowRight") { show(state.k + 1); event.preventDefault(); }
    if (event.key === "ArrowLeft") { show(state.k - 1); event.preventDefault(); }
  });
  el("stack").addEventListener("mousemove", hover);
  el("sequence").textContent = `${IDX.sequence} (${IDX.frames.length} frames, ${H} x ${W})`;
  const legend = el("legend");
  for (const [id, info] of Object.entries(IDX.classes)) {
    const swatch = document.createElement("span");
    swatch.className = "swatch";
    swatch.style.background = rgb(info.rgb);
    legend.append(swatch, `${info.name} (${id})`);
  }
  sizeStack();
  window.addEventListener("resize", sizeStack);
}

function sizeStack() {
  const stack = el("stack");
  stack.style.height = `${Math.round(stack.clientWidth * H * STRETCH / W)}px`;
}

async function show(k) {
  k = Math.max(0, Math.min(IDX.frames.length - 1, k));
  const started = performance.now();
  state.k = k;
  const entry = IDX.frames[k];
  el("slider").value = String(k);
  el("frame-label").textContent = `frame ${entry.frame} (${k + 1} of ${IDX.frames.length}), t ${entry.t.toFixed(2)} s, ` +
    `${entry.split}${entry.evaluate ? ", evaluated" : ""}`;
  document.body.dataset.frame = String(entry.frame);
  const decoded = [];
  for (const layer of IDX.layers) {
    const img = el(`tile-${layer}`);
    const on = state.visible.has(layer) && entry.layers.includes(layer);
    img.classList.toggle("hidden", !on);
    if (on) {
      const url = tileUrl(entry.frame, layer);
      if (img.getAttribute("src") !== url) img.src = url;
      decoded.push(img.decode());
    }
  }
  const arrays = await frameArrays(entry);
  await Promise.all(decoded);
  if (state.k !== k) return;  // a later frame was asked for meanwhile
  state.arrays = arrays;
  drawBev(entry, arrays);
  iouTable(entry);
  const ms = performance.now() - started;
  document.body.dataset.switchMs = ms.toFixed(1);
  document.body.dataset.ready = String(entry.frame);
  document.body.dataset.shown = String(++state.shown);  // counts completed shows (a test waits on it)
  el("timing").textContent = `shown in ${ms.toFixed(0)} ms`;
  for (const j of [k + 1, k - 1]) {  // preload the neighbours
    if (j >= 0 && j < IDX.frames.length) {
      frameArrays(IDX.frames[j]).catch(() => {});
      for (const layer of state.visible) new Image().src = tileUrl(IDX.frames[j].frame, layer);
    }
  }
}

function hover(event) {
  const entry = IDX.frames[state.k];
  const arrays = state.arrays;
  if (!arrays) return;
  const box = el("stack").getBoundingClientRect();
  const col = Math.floor((event.clientX - box.left) / box.width * W);
  const row = Math.floor((event.clientY - box.top) / box.height * H);
  if (row < 0 || row >= H || col < 0 || col >= W) return;
  const p = row * W + col;
  const range = arrays.range_cm[p] / 100;
  const lines = [`pixel row ${row}, column ${col}: range ${range > 0 ? range.toFixed(2) + " m" : "no return"}`];
  for (const layer of ["truth", "xdmap", "b1", "b2", "prediction"]) {
    const cls = arrays[`class_${layer}`];
    if (!cls) continue;
    const inst = arrays[`instance_${layer}`];
    lines.push(`${IDX.titles[layer].padEnd(34)} ${className(cls[p]).padEnd(14)} instance ${inst ? inst[p] : "-"}`);
  }
  el("hover").textContent = lines.join("\n");
  el("hover").dataset.pixel = String(p);
}

function topLayer(entry) {
  const order = IDX.layers.filter(l => l !== "camera" && state.visible.has(l) && entry.layers.includes(l));
  return order.length ? order[order.length - 1] : "range";
}

function toLidar(T, x, y, z) {
  return [T[0][0] * x + T[0][1] * y + T[0][2] * z + T[0][3], T[1][0] * x + T[1][1] * y + T[1][2] * z + T[1][3]];
}

function drawBev(entry, arrays) {
  const canvas = el("bev");
  const ctx = canvas.getContext("2d");
  const size = canvas.width, half = size / 2, scale = size / (2 * IDX.bev_range_m);
  const screen = (x, y) => [half - y * scale, half - x * scale];  // x forward is up, y left is left
  const T = entry.T_lidar_world;
  // the points first, written into the pixels (one ImageData, not a fillRect per point)
  const image = ctx.createImageData(size, size);
  const px = image.data;
  for (let i = 3; i < px.length; i += 4) px[i] = 255;
  const layer = topLayer(entry);
  const xs = arrays.point_x_dm, ys = arrays.point_y_dm, pix = arrays.point_pixel;
  const pointClass = arrays[`point_class_${layer}`] || null;
  const pixelClass = layer === "prediction" ? arrays.class_prediction : null;
  const lut = IDX.luts[layer === "intensity" ? "intensity" : "range"];
  const palette = {};
  for (const [id, info] of Object.entries(IDX.classes)) palette[id] = info.rgb;
  palette["0"] = [70, 70, 70];
  palette["255"] = [40, 40, 40];
  for (let i = 0; i < xs.length; i++) {
    const x = xs[i] / 10, y = ys[i] / 10;
    const u = Math.round(half - y * scale), v = Math.round(half - x * scale);
    if (u < 0 || v < 0 || u >= size || v >= size) continue;
    let colour;
    if (pointClass || pixelClass) {
      const c = pointClass ? pointClass[i] : (pix[i] >= 0 ? pixelClass[pix[i]] : 255);
      colour = palette[c] || palette["255"];
    } else if (layer === "intensity") {
      colour = lut[arrays.point_intensity_u8[i]];
    } else {
      colour = lut[Math.min(255, Math.round(Math.hypot(x, y) / IDX.max_range_m * 255))];
    }
    const o = (v * size + u) * 4;
    px[o] = colour[0];
    px[o + 1] = colour[1];
    px[o + 2] = colour[2];
  }
  ctx.putImageData(image, 0, 0);
  ctx.strokeStyle = "rgba(255,160,0,0.8)";
  for (const area of IDX.areas) {
    ctx.beginPath();
    area.polygon.forEach(([x, y], i) => {
      const [u, v] = screen(...toLidar(T, x, y, 0));
      if (i === 0) ctx.moveTo(u, v); else ctx.lineTo(u, v);
    });
    ctx.closePath();
    ctx.stroke();
  }
  ctx.strokeStyle = "rgba(255,255,255,0.5)";
  ctx.beginPath();
  IDX.path.forEach(([x, y], i) => {
    const [u, v] = screen(...toLidar(T, x, y, 0));
    if (i === 0) ctx.moveTo(u, v); else ctx.lineTo(u, v);
  });
  ctx.stroke();
  for (const e of IDX.elements) {
    const [x, y] = toLidar(T, e.x, e.y, e.z);
    if (Math.abs(x) > IDX.bev_range_m || Math.abs(y) > IDX.bev_range_m) continue;
    const [u, v] = screen(x, y);
    ctx.strokeStyle = rgb(IDX.classes[String(e.class)].rgb);
    ctx.lineWidth = 2;
    ctx.beginPath();
    if (e.shape === "cylinder") {
      ctx.arc(u, v, Math.max(3, e.radius * scale), 0, 2 * Math.PI);
    } else {  // a plate: its width across, along its yaw's tangent
      const dx = -Math.sin(e.yaw), dy = Math.cos(e.yaw);  // world direction along the plate
      const [ax, ay] = toLidar(T, e.x + dx * e.width / 2, e.y + dy * e.width / 2, e.z);
      const [bx, by] = toLidar(T, e.x - dx * e.width / 2, e.y - dy * e.width / 2, e.z);
      const [u1, v1] = screen(ax, ay), [u2, v2] = screen(bx, by);
      ctx.moveTo(u1, v1);
      ctx.lineTo(u2, v2);
    }
    ctx.stroke();
    ctx.lineWidth = 1;
  }
  ctx.fillStyle = "#fff";
  ctx.beginPath();
  ctx.moveTo(half, half - 7);
  ctx.lineTo(half - 4, half + 5);
  ctx.lineTo(half + 4, half + 5);
  ctx.fill();
  ctx.font = "12px sans-serif";
  ctx.fillText(`bird's-eye view, ${IDX.bev_range_m} m around the LiDAR; points: ${IDX.titles[layer]}`, 6, 14);
}

function iouTable(entry) {
  const table = el("iou");
  table.replaceChildren();
  const rows = Object.entries(entry.iou);
  if (!rows.length) {
    table.textContent = "no truth in this drive";
    return;
  }
  const names = Object.keys(rows[0][1]);
  const head = table.insertRow();
  head.innerHTML = "<th>layer</th>" + names.map(n => `<th>${n}</th>`).join("");
  for (const [layer, values] of rows) {
    const tr = table.insertRow();
    tr.insertCell().textContent = IDX.titles[layer];
    for (const n of names) tr.insertCell().textContent = values[n] === null ? "-" : values[n].toFixed(3);
  }
}

buildControls();
show(0);
