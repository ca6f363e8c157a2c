// Shared helpers of the dashboard pages: API calls, formatting, DOM building, plots.
export const API = "/api/v1";
export const FINAL = new Set(["succeeded", "failed", "cancelled"]);

export class ApiError extends Error {
  constructor(status, detail) {
    super(formatDetail(detail));
    this.status = status;
    this.detail = detail;
  }
}

/** The API's {"detail": ...} as one readable message (strings, or FastAPI's validation list). */
export function formatDetail(detail) {
  if (detail == null) return "unknown error";
  if (typeof detail === "string") return detail;
  if (Array.isArray(detail)) {
    return detail.map((d) => {
      const where = (d.loc || []).filter((p) => p !== "body").join(".");
      return where ? `${where}: ${d.msg}` : d.msg;
    }).join("\n");
  }
  return JSON.stringify(detail);
}

export async function api(path, options = {}) {
  let response;
  try {
    response = await fetch(API + path, { headers: { Accept: "application/json" }, ...options });
  } catch (err) {
    throw new ApiError(0, `the server cannot be reached (${err.message})`);
  }
  if (response.status === 401) askForToken();
  const text = await response.text();
  let body = null;
  try { body = text ? JSON.parse(text) : null; } catch { body = text; }
  if (!response.ok) {
    throw new ApiError(response.status, body && body.detail !== undefined ? body.detail : `HTTP ${response.status}`);
  }
  return body;
}

/**
 * The server was started with ARMCAL_API_TOKEN: a dialog asks for the token and posts it to
 * /api/v1/login, whose answer sets the session cookie (HttpOnly: this page never sees it, yet API
 * calls, event streams and downloads carry it). The page keeps no copy of the token.
 */
export function askForToken() {
  if (document.getElementById("token-dialog")) return;
  const input = h("input", { type: "password", id: "token", name: "token", required: true,
    autocomplete: "current-password", "aria-describedby": "token-hint" });
  const hint = h("p", { id: "token-hint", class: "small" },
    "This server protects its API (ARMCAL_API_TOKEN). Enter the token; this browser stays logged in to this site until it is closed.");
  const form = h("form", { method: "post", action: `${API}/login` },
    h("h2", { id: "token-h" }, "API token needed"), hint,
    h("label", { for: "token" }, "API token"), input,
    h("div", { class: "toolbar", style: "margin-top:.8rem" }, h("button", { type: "submit", id: "token-submit" }, "Log in")));
  form.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    let response;
    try {
      response = await fetch(`${API}/login`, { method: "POST", body: new URLSearchParams({ token: input.value }) });
    } catch (err) {
      hint.textContent = `The server cannot be reached (${err.message}).`;
      hint.className = "error";
      return;
    }
    if (response.ok) {
      location.reload();
      return;
    }
    hint.textContent = response.status === 401 ? "This token was not accepted by this server. Enter the current one."
      : `Login failed (HTTP ${response.status}).`;
    hint.className = "error";
    input.select();
  });
  const dialog = h("dialog", { id: "token-dialog", "aria-labelledby": "token-h" }, form);
  document.body.append(dialog);
  dialog.showModal();
}

export const postJSON = (path, body) => api(path, {
  method: "POST", body: JSON.stringify(body),
  headers: { "Content-Type": "application/json", Accept: "application/json" },
});

/** h("td", {class: "num", dataset: {value: 1}}, "text", child...) */
export function h(tag, attrs = {}, ...children) {
  const el = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v === null || v === undefined || v === false) continue;
    if (k === "class") el.className = v;
    else if (k === "dataset") Object.assign(el.dataset, v);
    else if (k.startsWith("on")) el.addEventListener(k.slice(2), v);
    else if (k === "text") el.textContent = v;
    else el.setAttribute(k, v === true ? "" : v);
  }
  for (const c of children.flat()) {
    if (c === null || c === undefined || c === false) continue;
    el.append(c instanceof Node ? c : document.createTextNode(String(c)));
  }
  return el;
}

export function fmt(value, digits = 3) {
  if (value === null || value === undefined || Number.isNaN(value)) return "—";
  if (typeof value !== "number") return String(value);
  if (value !== 0 && (Math.abs(value) >= 1e6 || Math.abs(value) < 10 ** -digits)) return value.toExponential(2);
  return value.toFixed(digits);
}

/** A numeric table cell: shows fmt(value), keeps the exact value in data-value. */
export function numCell(value, digits = 3, extra = {}) {
  return h("td", { class: "num", dataset: { value: value ?? "" }, ...extra }, fmt(value, digits));
}

export function fmtDate(iso) {
  if (!iso) return "—";
  const d = new Date(iso.endsWith("Z") || iso.includes("+") ? iso : iso + "Z");
  return d.toLocaleString(undefined, { year: "numeric", month: "short", day: "2-digit", hour: "2-digit", minute: "2-digit" });
}

export function badge(status) {
  return h("span", { class: `badge ${status}`, dataset: { status } }, status);
}

let algorithmsPromise = null;
/** /algorithms once per page: {key: {description, color, options, ...}} in display order. */
export function algorithms() {
  if (!algorithmsPromise) {
    algorithmsPromise = api("/algorithms").then((r) => Object.fromEntries(r.data.map((a) => [a.key, a])));
  }
  return algorithmsPromise;
}

export function swatch(color) {
  return h("span", { class: "swatch", style: `background:${color || "#555"}`, "aria-hidden": "true" });
}

export function methodLabel(key, algos) {
  const a = algos && algos[key];
  return h("span", { title: a ? a.description : key }, swatch(a && a.color), key);
}

export function stateBox(text, kind = "") {
  return h("div", { class: `state ${kind}`, role: kind === "error-state" ? "alert" : "status" }, text);
}

export function setBusy(container, text = "Loading…") {
  container.replaceChildren(stateBox(text));
  container.setAttribute("aria-busy", "true");
}

export function setError(container, err) {
  container.replaceChildren(stateBox(err instanceof Error ? err.message : String(err), "error-state"));
  container.removeAttribute("aria-busy");
}

const webgl = (() => {
  try {
    const c = document.createElement("canvas");
    return !!(c.getContext("webgl") || c.getContext("experimental-webgl"));
  } catch { return false; }
})();

let plotlyPromise = null;
/** plotly.js (the strict bundle in frontend/vendor, no eval), loaded once, in parallel with the API calls. */
export function loadPlotly() {
  if (window.Plotly) return Promise.resolve(window.Plotly);
  if (!plotlyPromise) {
    plotlyPromise = new Promise((resolve, reject) => {
      const script = document.createElement("script");
      script.src = "/static/vendor/plotly-strict.min.js";
      script.async = true;
      script.onload = () => { performance.mark("plotly-ready"); resolve(window.Plotly); };
      script.onerror = () => reject(new Error("plotly.js could not be loaded from /static/vendor/plotly-strict.min.js"));
      document.head.append(script);
    });
  }
  return plotlyPromise;
}
if (document.body && document.body.dataset.page !== "sessions") loadPlotly().catch(() => {});

/** Resolves once the browser has painted the next frame (a task after the frame's callbacks). */
const afterPaint = () => new Promise((resolve) => requestAnimationFrame(() => setTimeout(resolve, 0)));

// trace types Plotly draws with WebGL (into canvases under .gl-container); the rest are SVG
const GL_TRACES = new Set(["scattergl", "scatterpolargl", "splom", "parcoords", "scatter3d", "surface", "mesh3d",
  "cone", "streamtube", "isosurface", "volume"]);

/**
 * Why Plotly.react resolved on `target` without drawing `data` (null when it drew): its
 * "WebGL is not supported" box, no WebGL canvas for WebGL traces, fewer SVG trace groups
 * than visible SVG traces.
 */
function notDrawn(target, data) {
  if (target.querySelector(".no-webgl")) return "WebGL is not available in this browser";
  const shown = data.filter((t) => t.visible !== false && t.visible !== "legendonly");
  const gl = shown.filter((t) => GL_TRACES.has(t.type)).length;
  const canvases = [...target.querySelectorAll(".gl-container canvas")].filter((c) => c.width > 0 && c.height > 0);
  if (gl && !canvases.length) return "its WebGL canvas is missing";
  if (target.querySelectorAll("g.trace, g.hm").length < shown.length - gl) return "its traces were not drawn";
  return null;
}

/** `text` broken at spaces into lines of at most `chars` characters, joined by <br>. */
function wrapWords(text, chars) {
  const lines = [];
  for (const word of String(text).split(" ")) {
    const last = lines.length - 1;
    if (last >= 0 && (lines[last] + " " + word).length <= chars) lines[last] += " " + word;
    else lines.push(word);
  }
  return lines.join("<br>");
}

/**
 * A figure's layout for a narrow window: the legend goes under the figure in two columns instead
 * of above it, where its rows would run over the plot (the figure grows by the legend's height
 * from the container's min-height `height`, so the plot keeps its size); subplot titles are
 * wrapped to the width of their subplot, with room above for their lines.
 */
function narrowLayout(layout, data, width, height) {
  const plotWidth = width - (layout.margin?.l ?? 80) - (layout.margin?.r ?? 80);
  let titleLines = 1;
  const annotations = (layout.annotations || []).map((a) => {
    const axis = Object.entries(layout).find(([k, v]) => /^xaxis\d*$/.test(k) && v?.domain
      && v.domain[0] <= a.x && a.x <= v.domain[1]);
    if (a.xref !== "paper" || a.showarrow !== false || !axis || String(a.text).includes("<br>")) return a;
    const px = (axis[1].domain[1] - axis[1].domain[0]) * plotWidth;
    const size = Math.min(a.font?.size || 16, 12);
    const text = wrapWords(a.text, Math.max(10, Math.floor(px / (0.6 * size))));
    titleLines = Math.max(titleLines, text.split("<br>").length);
    return { ...a, text, font: { ...(a.font || {}), size } };
  });
  const top = Math.max(layout.margin?.t ?? 40, 16 * titleLines + 16);
  const entries = data.filter((t) => t.showlegend !== false && t.name).length;
  if (layout.showlegend === false || entries < 2) return { ...layout, annotations, margin: { ...layout.margin, t: top } };
  const legendHeight = 20 * Math.ceil(entries / 2) + 16;
  return { ...layout, annotations, height: height + legendHeight, margin: { ...layout.margin, t: top },
    legend: { ...(layout.legend || {}), orientation: "h", entrywidthmode: "fraction", entrywidth: 0.5, font: { size: 10 },
      x: 0, xanchor: "left", y: 0, yanchor: "bottom", yref: "container" } };
}

/**
 * Fetch a figure from the API and draw it with Plotly.react into `container`
 * (a .plot element). After Plotly has drawn (its WebGL canvas or SVG traces are there, no
 * "WebGL is not supported" box) and the frame is painted, container.dataset.rendered = "true"
 * and the performance mark "rendered:<container id>" is set
 * (tests and scripts wait on it); on an error, or a figure Plotly could not draw, it is
 * "error", with no data "empty".
 */
export async function renderPlot(container, path, { emptyText, figure } = {}) {
  container.dataset.rendered = "false";
  container.setAttribute("aria-busy", "true");
  let state = container.querySelector(".plot-state");
  if (!state) { state = h("div", { class: "plot-state", role: "status" }); container.append(state); }
  state.textContent = "Loading plot…";
  const started = performance.now();
  let fig;
  try {
    [fig] = await Promise.all([figure || api(path), loadPlotly()]);
  } catch (err) {
    container.removeAttribute("aria-busy");
    if (err.status === 404 && emptyText) {
      state.textContent = emptyText;
      container.dataset.rendered = "empty";
    } else {
      state.textContent = `Plot not available: ${err.message}`;
      state.classList.add("error");
      container.dataset.rendered = "error";
    }
    return null;
  }
  const fetched = performance.now();
  if (!webgl) {   // e.g. a remote desktop without GPU: draw SVG traces instead of WebGL
    for (const t of fig.data) if (t.type === "scattergl") t.type = "scatter";
  }
  let target = container.querySelector(".plot-target");
  if (!target) { target = h("div", { class: "plot-target" }); container.prepend(target); }
  // the card's heading names the plot: drop the figure's own title (kept in the API for downloads)
  const narrow = container.clientWidth < 600;
  let layout = { ...fig.layout, autosize: true, title: { text: "" },
    margin: { ...(fig.layout.margin || {}), t: fig.layout.margin?.t > 80 ? 70 : 40, ...(narrow ? { l: 52, r: 12 } : {}) } };
  delete layout.width;
  if (narrow) layout = narrowLayout(layout, fig.data, container.clientWidth, parseFloat(getComputedStyle(container).minHeight) || 320);
  await window.Plotly.react(target, fig.data, layout,
    { responsive: true, displaylogo: false, modeBarButtonsToRemove: ["lasso2d", "select2d"] });
  await afterPaint();
  container.removeAttribute("aria-busy");
  const problem = notDrawn(target, fig.data);
  if (problem) {
    state.textContent = `Plot not drawn: ${problem}`;
    state.classList.add("error");
    container.dataset.rendered = "error";
    return null;
  }
  container.dataset.rendered = "true";
  if (container.id) performance.mark(`rendered:${container.id}`);
  container.dataset.fetchMs = String(Math.round(fetched - started));
  container.dataset.renderMs = String(Math.round(performance.now() - started));
  return fig;
}

export function plotBox(id, title, { tall = false, minWidth = null } = {}) {
  const box = h("div", { class: `plot${tall ? " tall" : ""}`, id, role: "figure", "aria-label": title, dataset: { rendered: "false" },
    style: minWidth ? `min-width:${minWidth}px` : null });
  return minWidth ? h("div", { class: "table-wrap" }, box) : box;
}

/** A card with a visible heading and one plot. */
export function plotCard(id, title, options = {}) {
  return h("section", { class: "card", "aria-labelledby": `${id}-h` }, h("h2", { id: `${id}-h` }, title), plotBox(id, title, options));
}

export function idFromPath() {
  const last = location.pathname.replace(/\/+$/, "").split("/").pop();
  const id = Number(last);
  return Number.isInteger(id) && id > 0 ? id : null;
}

/** Download link with a visible label. */
export function download(href, label) {
  return h("a", { class: "button secondary", href, download: "" }, label);
}
