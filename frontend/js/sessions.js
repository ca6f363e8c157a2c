// "/": the sessions list and the upload form (file picker and drag-and-drop).
import { api, askForToken, fmt, fmtDate, h, setError, stateBox, algorithms, methodLabel, formatDetail } from "./common.js";

const app = document.getElementById("app");

function field(label, control, hint) {
  const id = control.id;
  const hintEl = hint ? h("span", { class: "hint", id: `${id}-hint` }, hint) : null;
  if (hintEl) control.setAttribute("aria-describedby", `${id}-hint`);
  return h("div", { class: "field" }, h("label", { for: id }, label), control, hintEl);
}

function select(id, name, options, value) {
  return h("select", { id, name }, options.map(([v, t]) => h("option", { value: v, selected: v === value }, t)));
}

function uploadForm(robots) {
  const fileInput = h("input", { type: "file", id: "file", name: "file", accept: ".csv,.json,text/csv,application/json",
    required: true, "aria-describedby": "file-error file-hint" });
  const fileName = h("div", { class: "file-name", id: "file-name", "aria-live": "polite" });
  const fileError = h("div", { class: "error", id: "file-error", role: "alert", "aria-live": "assertive" });
  const drop = h("div", { class: "dropzone", id: "dropzone" },
    h("label", { for: "file" }, h("strong", {}, "Measurement file"), " — drop a CSV or JSON here, or choose one: "),
    fileInput, fileName, fileError,
    h("div", { class: "hint small muted", id: "file-hint" },
      "CSV header q1..q6 (deg), then L (cable, mm) or x,y,z (position, mm), optional split (train/test); " +
      "several targets: q1..q6, target, x, y, z (one row per pose and target); poses: q1..q6, x, y, z, qw, qx, qy, qz " +
      "(or rx, ry, rz in deg); cells separated by commas, semicolons, tabs or spaces."),
    h("div", { class: "small", id: "templates" }, "Templates: ",
      [["cable", "csv"], ["cable", "json"], ["position", "csv"], ["position", "json"], ["targets", "csv"], ["pose", "csv"]].flatMap(([m, f], i) => [i ? " · " : "",
        h("a", { href: `/api/v1/templates/session.${f}?measurement=${m}`, download: "", dataset: { template: `${m}-${f}` } },
          `${m} ${f.toUpperCase()}`)])));
  const setFile = (file) => {
    fileName.textContent = file ? `${file.name} (${(file.size / 1024).toFixed(1)} KiB)` : "";
    fileError.textContent = "";
    fileInput.removeAttribute("aria-invalid");
    if (file && !document.getElementById("name").value) {
      document.getElementById("name").placeholder = file.name.replace(/\.(csv|json)$/i, "");
    }
  };
  fileInput.addEventListener("change", () => setFile(fileInput.files[0]));
  for (const ev of ["dragenter", "dragover"]) {
    drop.addEventListener(ev, (e) => { e.preventDefault(); drop.classList.add("over"); });
  }
  drop.addEventListener("dragleave", () => drop.classList.remove("over"));
  drop.addEventListener("drop", (e) => {
    e.preventDefault();
    drop.classList.remove("over");
    const files = e.dataTransfer && e.dataTransfer.files;
    if (!files || !files.length) return;
    fileInput.files = files;
    setFile(files[0]);
  });

  const robotOptions = robots.map((r) => [r.key, `${r.key} — ${r.name}`]);
  const form = h("form", { id: "upload-form", novalidate: true },
    drop,
    h("div", { class: "row", style: "margin-top:.8rem" },
      field("Name", h("input", { type: "text", id: "name", name: "name", class: "wide", maxlength: 200 }),
        "default: the file name"),
      field("Robot", select("robot", "robot", robotOptions, robots.some((r) => r.key === "irb120") ? "irb120" : robotOptions[0]?.[0]),
        robots.some((r) => r.key === "irb120_mdh")
          ? "irb120_mdh (modified DH) for laser-tracker data of an IRB120" : null),
      field("Measurement", select("measurement", "measurement",
        [["", "from the columns"], ["cable", "cable length (L)"], ["position", "3-D position (x, y, z; several targets: a target column)"],
          ["pose", "pose (x, y, z and qw, qx, qy, qz or rx, ry, rz)"]], "")),
      field("Angle unit", select("angle_unit", "angle_unit", [["", "deg (default)"], ["deg", "deg"], ["rad", "rad"]], "")),
      field("Length unit", select("length_unit", "length_unit", [["", "mm (default)"], ["mm", "mm"], ["m", "m"]], ""))),
    h("div", { class: "row" },
      field("Anchor guess x,y,z [mm]", h("input", { type: "text", id: "anchor", name: "anchor", class: "wide",
        placeholder: "e.g. 245,-456,6.65", inputmode: "decimal" }), "cable exit point in the robot base frame"),
      field("Tool guess x,y,z [mm]", h("input", { type: "text", id: "tool", name: "tool", class: "wide",
        placeholder: "e.g. 5,-5,100", inputmode: "decimal" }), "tool point in the flange frame"),
      field("Tool points per target [mm]", h("input", { type: "text", id: "tools", name: "tools", class: "wide",
        placeholder: "e.g. SMR1=0,0,124; SMR3=151,-4,125" }), "several targets: NAME=x,y,z separated by ';' (a target left out is guessed from the data)"),
      field("Orientation weight [mm/deg]", h("input", { type: "text", id: "orientation_weight", name: "orientation_weight",
        placeholder: "auto", inputmode: "decimal" }), "pose data: mm of position residual worth one degree; auto: from a first fit"),
      h("div", { class: "field" },
        h("label", { class: "check" }, h("input", { type: "checkbox", name: "fix_anchor", id: "fix_anchor" }), "fix the anchor"),
        h("label", { class: "check" }, h("input", { type: "checkbox", name: "fix_tool", id: "fix_tool" }), "fix the tool point"),
        h("label", { class: "check" }, h("input", { type: "checkbox", name: "fit_offset", id: "fit_offset", checked: true }),
          "fit the cable zero offset L0"))),
    h("div", { class: "row" },
      h("button", { type: "submit", id: "upload-button" }, "Upload session"),
      h("span", { id: "upload-status", role: "status", class: "muted" })));

  form.addEventListener("submit", async (e) => {
    e.preventDefault();
    const button = document.getElementById("upload-button");
    const status = document.getElementById("upload-status");
    fileError.textContent = "";
    fileInput.removeAttribute("aria-invalid");
    const file = fileInput.files[0];
    if (!file) {
      fileError.textContent = "file: choose or drop a measurement file first";
      fileInput.setAttribute("aria-invalid", "true");
      fileInput.focus();
      return;
    }
    const data = new FormData();
    data.append("file", file, file.name);
    for (const name of ["name", "robot", "measurement", "angle_unit", "length_unit", "anchor", "tool", "orientation_weight"]) {
      const v = form.elements[name].value.trim();
      if (v) data.append(name, v);
    }
    for (const t of form.elements.tools.value.split(";").map((v) => v.trim()).filter(Boolean)) data.append("tools", t);
    for (const name of ["fix_anchor", "fix_tool", "fit_offset"]) data.append(name, form.elements[name].checked ? "true" : "false");
    button.disabled = true;
    status.textContent = "Uploading and checking…";
    try {
      const response = await fetch("/api/v1/sessions", { method: "POST", body: data });
      if (response.status === 401) askForToken();
      const body = await response.json().catch(() => ({}));
      if (!response.ok) {
        fileError.textContent = formatDetail(body.detail ?? `HTTP ${response.status}`);
        fileInput.setAttribute("aria-invalid", "true");
        status.textContent = "Not uploaded: nothing was stored.";
        return;
      }
      status.textContent = `Session ${body.id} created.`;
      location.assign(`/sessions/${body.id}`);
    } catch (err) {
      fileError.textContent = `upload failed: ${err.message}`;
      status.textContent = "";
    } finally {
      button.disabled = false;
    }
  });
  return h("section", { class: "card", "aria-labelledby": "upload-h" }, h("h2", { id: "upload-h" }, "Upload a measurement session"), form);
}

function sessionsTable(sessions, stats, algos) {
  if (!sessions.length) {
    return stateBox("No sessions yet. Upload a measurement file above (or start the server with --demo).");
  }
  const byId = Object.fromEntries(stats.map((s) => [s.session_id, s]));
  const rows = sessions.map((s) => {
    const st = byId[s.id] || {};
    const best = st.best_job_id
      ? h("td", { class: "num", dataset: { value: st.best_rmse } },
          h("a", { href: `/jobs/${st.best_job_id}`, title: `job ${st.best_job_id}, ${st.best_split} RMSE` }, fmt(st.best_rmse)),
          " ", h("span", { class: "small" }, methodLabel(st.best_algorithm, algos)))
      : h("td", { class: "num muted" }, st.n_active ? "running…" : "—");
    return h("tr", { dataset: { sessionId: s.id } },
      h("td", { class: "num" }, s.id),
      h("td", {}, h("a", { href: `/sessions/${s.id}` }, s.name), s.filename && s.filename !== s.name ? h("div", { class: "small muted" }, s.filename) : null),
      h("td", {}, s.robot_key),
      h("td", {}, s.measurement),
      h("td", { class: "num" }, s.n_samples),
      h("td", { class: "num" }, `${st.n_succeeded || 0}/${st.n_jobs || 0}`, st.n_failed ? h("span", { class: "small", style: "color:var(--bad)" }, ` (${st.n_failed} failed)`) : null),
      best,
      h("td", {}, fmtDate(s.created_at)));
  });
  return h("div", { class: "table-wrap" }, h("table", { id: "sessions-table" },
    h("caption", { class: "small muted", style: "text-align:left" }, "Best RMSE: lowest test-split RMSE after calibration over the session's runs."),
    h("thead", {}, h("tr", {}, ["id", "name", "robot", "measurement", "points", "runs ok/all", "best RMSE [mm]", "created"]
      .map((t, i) => h("th", { class: [0, 4, 5, 6].includes(i) ? "num" : null, scope: "col" }, t)))),
    h("tbody", {}, rows)));
}

const PAGE_SIZE = 50;

/** The page number (1-based) kept in the URL (?page=N), so a page of the list can be linked. */
function pageFromUrl() {
  const page = Number(new URLSearchParams(location.search).get("page"));
  return Number.isInteger(page) && page > 0 ? page : 1;
}

/** "Sessions 51–100 of 10,000" and first / previous / next / last buttons. */
function pager(page, count, go) {
  const pages = Math.max(1, Math.ceil(count / PAGE_SIZE));
  const first = count ? (page - 1) * PAGE_SIZE + 1 : 0;
  const last = Math.min(count, page * PAGE_SIZE);
  const button = (id, label, target, text) => h("button", { type: "button", id, class: "secondary", "aria-label": label,
    disabled: target < 1 || target > pages || target === page, onclick: () => go(target) }, text);
  return h("nav", { class: "toolbar pager", id: "sessions-pager", "aria-label": "Pages of sessions" },
    button("pager-first", "first page", 1, "« first"), button("pager-prev", "previous page", page - 1, "‹ previous"),
    h("span", { id: "sessions-count", role: "status", dataset: { count, page, pages } },
      `Sessions ${first.toLocaleString()}–${last.toLocaleString()} of ${count.toLocaleString()} (page ${page} of ${pages})`),
    button("pager-next", "next page", page + 1, "next ›"), button("pager-last", "last page", pages, "last »"));
}

async function showPage(page, algos) {
  const box = document.getElementById("sessions");
  box.setAttribute("aria-busy", "true");
  const skip = (page - 1) * PAGE_SIZE;
  const [sessions, stats] = await Promise.all([
    api(`/sessions?skip=${skip}&limit=${PAGE_SIZE}`), api(`/sessions/stats?skip=${skip}&limit=${PAGE_SIZE}`)]);
  const pages = Math.max(1, Math.ceil(sessions.count / PAGE_SIZE));
  if (page > pages) return showPage(pages, algos);
  const go = (target) => {
    const url = new URL(location.href);
    url.searchParams.set("page", String(target));
    history.pushState({ page: target }, "", url);
    showPage(target, algos).catch((err) => setError(box, err));
  };
  box.replaceChildren(...(sessions.count > PAGE_SIZE ? [pager(page, sessions.count, go)] : []),
    sessionsTable(sessions.data, stats.data, algos),
    h("p", { class: "small muted", id: "sessions-total" }, `${sessions.count.toLocaleString()} session(s) in all.`));
  box.removeAttribute("aria-busy");
  box.dataset.page = String(page);
}

async function main() {
  document.title = "Sessions · ArmCal";
  const listCard = h("section", { class: "card", "aria-labelledby": "list-h" }, h("h2", { id: "list-h" }, "Measurement sessions"),
    h("div", { id: "sessions" }, stateBox("Loading sessions…")));
  app.replaceChildren(h("h1", {}, "Sessions"), listCard);
  try {
    const [robots, algos] = await Promise.all([api("/robots"), algorithms()]);
    app.insertBefore(uploadForm(robots.data), listCard);
    await showPage(pageFromUrl(), algos);
    window.addEventListener("popstate", () => showPage(pageFromUrl(), algos).catch((err) => setError(document.getElementById("sessions"), err)));
    app.dataset.ready = "true";
  } catch (err) {
    setError(document.getElementById("sessions"), err);
    app.dataset.ready = "error";
  }
}

main();
