// "/sessions/{id}": summary, nominal tool positions / measurements, the calibrate form, the runs.
import { api, postJSON, fmt, fmtDate, h, badge, setError, stateBox, algorithms, methodLabel, renderPlot,
  plotBox, idFromPath, FINAL, swatch } from "./common.js";
import { planCard } from "./planning.js";

const app = document.getElementById("app");
const sessionId = idFromPath();

function summaryCard(summary) {
  const s = summary.session;
  const split = summary.split.from_file
    ? `${summary.split.train} train / ${summary.split.test} test (from the file)`
    : "drawn per run from its test fraction (no split column)";
  const ranges = [...summary.joints_deg, ...summary.measurements_mm, ...summary.tool_points_mm];
  return h("section", { class: "card", "aria-labelledby": "sum-h" },
    h("h2", { id: "sum-h" }, "Summary"),
    h("dl", { class: "kv", id: "summary" },
      h("dt", {}, "points"), h("dd", { dataset: { field: "points" } }, summary.n_points),
      h("dt", {}, "split"), h("dd", {}, split),
      h("dt", {}, "robot"), h("dd", {}, s.robot_key),
      h("dt", {}, "measurement"), h("dd", { id: "session-measurement" }, s.measurement === "cable" ? "cable length L"
        : s.measurement === "pose" ? "pose: position x, y, z and orientation" : "3-D position x, y, z"),
      s.targets ? [h("dt", {}, "targets"), h("dd", { id: "session-targets" }, s.targets.join(", "))] : null,
      s.tools ? [h("dt", {}, "tool guesses per target [mm]"), h("dd", { id: "session-tools" },
        Object.entries(s.tools).map(([t, p]) => `${t}: ${p.map((v) => fmt(v, 2)).join(", ")}`).join("; "))] : null,
      s.measurement === "pose" ? [h("dt", {}, "orientation weight"), h("dd", { id: "session-orientation-weight" },
        s.orientation_weight === "auto" ? "auto (from a first fit)" : `${fmt(s.orientation_weight, 3)} mm/deg`)] : null,
      h("dt", {}, "anchor guess [mm]"), h("dd", {}, s.anchor ? s.anchor.map((v) => fmt(v, 2)).join(", ") + (s.fix_anchor ? " (fixed)" : " (fitted)") : "— (fitted from the data)"),
      h("dt", {}, "tool guess [mm]"), h("dd", {}, s.tool ? s.tool.map((v) => fmt(v, 2)).join(", ") + (s.fix_tool ? " (fixed)" : " (fitted)") : "— (robot default, fitted)"),
      s.measurement === "cable" ? [h("dt", {}, "cable offset L0"), h("dd", {}, s.fit_offset ? "fitted" : "not fitted")] : null,
      h("dt", {}, "file"), h("dd", {}, s.filename || "—"),
      h("dt", {}, "created"), h("dd", {}, fmtDate(s.created_at))),
    h("h3", {}, "Ranges"),
    h("div", { class: "table-wrap" }, h("table", { id: "ranges" },
      h("thead", {}, h("tr", {}, h("th", { scope: "col" }, "quantity"), h("th", { class: "num", scope: "col" }, "min"),
        h("th", { class: "num", scope: "col" }, "max"), h("th", { scope: "col" }, "unit"))),
      h("tbody", {}, ranges.map((r, i) => h("tr", {},
        h("td", {}, i >= summary.joints_deg.length + summary.measurements_mm.length ? `nominal tool ${r.name}` : r.name),
        h("td", { class: "num" }, fmt(r.min, 2)), h("td", { class: "num" }, fmt(r.max, 2)), h("td", {}, r.unit)))))));
}

function optionControl(key, opt) {
  const id = `opt-${key}-${opt.name}`;
  const hint = h("span", { class: "hint", id: `${id}-hint` },
    `${opt.type ? opt.type + ". " : ""}${opt.description.replace(/``/g, "").replace(/:class:`~?[\w.]*?(\w+)`/g, "$1").replace(/:func:`~?[\w.]*?(\w+)`/g, "$1")}`);
  const common = { id, name: opt.name, "aria-describedby": `${id}-hint`, dataset: { key, option: opt.name, control: opt.control } };
  let input;
  if (opt.control === "bool") {
    input = h("input", { type: "checkbox", checked: !!opt.default, ...common });
    return h("div", { class: "field" }, h("label", { class: "check", for: id }, input, opt.name), hint);
  }
  if (opt.control === "choice") {
    input = h("select", common, opt.choices.map((c) => h("option", { value: c, selected: c === opt.default }, c)));
  } else if (opt.control === "int" || opt.control === "float") {
    input = h("input", { type: "number", step: opt.control === "int" ? "1" : "any", value: String(opt.default), ...common });
  } else {
    input = h("input", { type: "text", class: "wide", value: opt.control === "str" ? opt.default : JSON.stringify(opt.default), ...common });
  }
  return h("div", { class: "field" }, h("label", { for: id }, opt.name, h("span", { class: "muted", style: "font-weight:400" }, ` (default ${JSON.stringify(opt.default)})`)), input, hint);
}

function readOption(input, opt) {
  // returns [changed, value] or throws with a message naming the option
  let value;
  if (opt.control === "bool") value = input.checked;
  else if (opt.control === "int" || opt.control === "float") {
    if (input.value.trim() === "") throw new Error(`options.${input.dataset.key}.${opt.name}: give a number`);
    value = Number(input.value);
    if (!Number.isFinite(value) || (opt.control === "int" && !Number.isInteger(value))) {
      throw new Error(`options.${input.dataset.key}.${opt.name}: expected ${opt.control === "int" ? "an integer" : "a number"}, got ${input.value}`);
    }
  } else if (opt.control === "str" || opt.control === "choice") value = input.value;
  else {
    try { value = JSON.parse(input.value); } catch {
      throw new Error(`options.${input.dataset.key}.${opt.name}: expected JSON (e.g. ${JSON.stringify(opt.default)}), got ${input.value}`);
    }
  }
  return [JSON.stringify(value) !== JSON.stringify(opt.default), value];
}

function calibrateForm(session, algos, onQueued) {
  const keys = Object.keys(algos);
  const check = Object.fromEntries(keys.map((k) => [k, h("input", { type: "checkbox", id: `m-${k}`, name: "method", value: k,
    checked: k === "lm", disabled: !algos[k].available })]));
  const boxes = keys.map((k) => h("label", { for: `m-${k}` }, check[k],
    h("span", {}, swatch(algos[k].color), h("strong", {}, k), h("span", { class: "desc" }, algos[k].available ? algos[k].description : `not available: ${algos[k].error}`))));
  const optionsBox = h("div", { id: "options" });
  const renderOptions = () => {
    const chosen = keys.filter((k) => check[k].checked);
    const open = new Set([...optionsBox.querySelectorAll("details[open]")].map((d) => d.dataset.key));
    optionsBox.replaceChildren(...chosen.map((k) => h("details", { class: "opts", dataset: { key: k }, open: open.has(k) },
      h("summary", {}, swatch(algos[k].color), `${k} options`, h("span", { class: "muted small", style: "font-weight:400" }, ` — ${algos[k].summary || algos[k].description}`)),
      algos[k].options.length ? h("div", { class: "opt-grid" }, algos[k].options.map((o) => optionControl(k, o))) : h("p", { class: "muted" }, "no options"))));
    if (!chosen.length) optionsBox.replaceChildren(h("p", { class: "muted small" }, "Choose at least one method."));
  };
  const setAll = (on) => { for (const k of keys) if (!check[k].disabled) check[k].checked = on; renderOptions(); };
  const error = h("div", { class: "error", id: "calibrate-error", role: "alert" });
  const status = h("div", { class: "notice", id: "calibrate-status", role: "status" });
  const form = h("form", { id: "calibrate-form", novalidate: true },
    h("fieldset", {}, h("legend", {}, "Methods"),
      h("div", { class: "toolbar" },
        h("button", { type: "button", class: "secondary", id: "select-all", onclick: () => setAll(true) }, `All ${keys.length}`),
        h("button", { type: "button", class: "secondary", id: "select-none", onclick: () => setAll(false) }, "None")),
      h("div", { class: "methods", onchange: renderOptions }, boxes)),
    h("fieldset", {}, h("legend", {}, "Options (defaults shown; only changed values are sent)"), optionsBox),
    h("div", { class: "row" },
      h("div", { class: "field" }, h("label", { for: "seed" }, "Seed"),
        h("input", { type: "number", id: "seed", name: "seed", value: "0", min: "0", step: "1", "aria-describedby": "seed-hint" }),
        h("span", { class: "hint", id: "seed-hint" }, "random_state of the method and of the split")),
      h("div", { class: "field" }, h("label", { for: "test_fraction" }, "Test fraction"),
        h("input", { type: "number", id: "test_fraction", name: "test_fraction", value: "0.2", min: "0", max: "0.9", step: "0.05",
          disabled: session.has_split, "aria-describedby": "tf-hint" }),
        h("span", { class: "hint", id: "tf-hint" }, session.has_split ? "the file's split column is used" : "share of points held out (never fitted)")),
      h("button", { type: "submit", id: "calibrate-button" }, "Calibrate")),
    error, status);
  renderOptions();
  form.addEventListener("submit", async (e) => {
    e.preventDefault();
    error.textContent = ""; status.textContent = "";
    const chosen = keys.filter((k) => check[k].checked);
    if (!chosen.length) { error.textContent = "algorithms: choose at least one method"; return; }
    const options = {};
    try {
      for (const k of chosen) {
        for (const opt of algos[k].options) {
          const input = form.querySelector(`#opt-${k}-${opt.name}`);
          const [changed, value] = readOption(input, opt);
          if (changed) (options[k] ||= {})[opt.name] = value;
        }
      }
    } catch (err) { error.textContent = err.message; return; }
    const seed = Number(document.getElementById("seed").value || 0);
    const body = { session_id: session.id, seed };
    if (!session.has_split) body.test_fraction = Number(document.getElementById("test_fraction").value || 0.2);
    if (chosen.length === 1) Object.assign(body, { algorithm: chosen[0], options: options[chosen[0]] || {} });
    else Object.assign(body, { algorithms: chosen.length === keys.length ? "all" : chosen, options });
    const button = document.getElementById("calibrate-button");
    button.disabled = true;
    try {
      const jobs = await postJSON("/jobs", body);
      const ids = jobs.map((j) => j.id);
      status.replaceChildren(`Queued ${jobs.length} run${jobs.length > 1 ? "s" : ""}: `,
        ...jobs.flatMap((j, i) => [i ? ", " : "", h("a", { href: `/jobs/${j.id}` }, `${j.algorithm} (job ${j.id})`)]),
        ...(jobs.length > 1 ? [" — ", h("a", { href: `/compare?job_ids=${ids.join(",")}`, id: "compare-queued" }, "compare them")] : []));
      onQueued(ids);
    } catch (err) {
      error.textContent = err.message;
    } finally {
      button.disabled = false;
    }
  });
  return h("section", { class: "card", "aria-labelledby": "cal-h" }, h("h2", { id: "cal-h" }, "Calibrate"), form);
}

function jobsTable(jobs, results, algos) {
  if (!jobs.length) return stateBox("No runs yet: choose methods above and press Calibrate.");
  return h("div", { class: "table-wrap" }, h("table", { id: "jobs-table" },
    h("thead", {}, h("tr", {}, ["job", "method", "state", "progress", "test RMSE [mm]", "test Std (mean abs) [mm]", "test Max [mm]", "fit [s]", "created"]
      .map((t, i) => h("th", { scope: "col", class: [0, 3, 4, 5, 6, 7].includes(i) ? "num" : null }, t)))),
    h("tbody", {}, jobs.map((j) => {
      const r = results[j.id];
      const m = r && (r.test || r.train);
      return h("tr", { dataset: { jobId: j.id, status: j.status } },
        h("td", { class: "num" }, h("a", { href: `/jobs/${j.id}` }, j.id)),
        h("td", {}, methodLabel(j.algorithm, algos)),
        h("td", {}, badge(j.status), j.error ? h("div", { class: "small", style: "color:var(--bad);max-width:40ch" }, j.error) : null),
        h("td", { class: "num progress-cell" }, FINAL.has(j.status) && j.status !== "succeeded" ? "—" : [
          h("progress", { max: "100", value: String(j.progress), "aria-label": `job ${j.id} progress` }),
          h("span", { class: "small" }, ` ${Math.round(j.progress)} %`)]),
        h("td", { class: "num" }, fmt(m?.rmse)), h("td", { class: "num" }, fmt(m?.std)), h("td", { class: "num" }, fmt(m?.max)),
        h("td", { class: "num" }, fmt(r?.fit_seconds, 3)),
        h("td", {}, fmtDate(j.created_at)));
    }))));
}

/** Delete the session with its runs, after a confirmation; the API refuses while runs are unfinished. */
function deleteCard(s) {
  const message = h("div", { class: "error", id: "delete-error", role: "alert" });
  const button = h("button", { type: "button", class: "secondary danger", id: "delete-session" }, "Delete session…");
  button.addEventListener("click", async () => {
    const runs = Number(document.getElementById("jobs").dataset.count || 0);
    if (!confirm(`Delete session ${s.id} "${s.name}" with its ${s.n_samples} points and ${runs} run(s)? This cannot be undone.`)) return;
    button.disabled = true;
    message.textContent = "";
    try {
      await api(`/sessions/${s.id}`, { method: "DELETE" });
      location.assign("/");
    } catch (err) {
      message.textContent = err.message;
      button.disabled = false;
    }
  });
  return h("section", { class: "card", "aria-labelledby": "del-h" }, h("h2", { id: "del-h" }, "Delete"),
    h("p", { class: "small muted" }, "Removes the session, its points, runs and results. Unfinished runs must be cancelled first."),
    button, message);
}

let pollTimer = null;
async function refreshJobs(algos) {
  const box = document.getElementById("jobs");
  const compareLink = document.getElementById("compare-session");
  try {
    const jobs = (await api(`/jobs?session_id=${sessionId}&limit=1000`)).data;
    const done = jobs.filter((j) => j.status === "succeeded").map((j) => j.id);
    const results = {};
    if (done.length) {
      const table = await api(`/compare?job_ids=${done.join(",")}`);
      for (const row of table.rows) results[row.job_id] = row;
    }
    box.replaceChildren(jobsTable(jobs, results, algos));
    const active = jobs.filter((j) => !FINAL.has(j.status)).length;
    box.dataset.active = String(active);
    box.dataset.count = String(jobs.length);
    box.dataset.allFinal = active === 0 ? "true" : "false";
    compareLink.hidden = done.length < 1;
    compareLink.href = `/compare?job_ids=${done.slice().reverse().join(",")}`;
    compareLink.textContent = `Compare the ${done.length} finished run${done.length === 1 ? "" : "s"}`;
    clearTimeout(pollTimer);
    if (active) pollTimer = setTimeout(() => refreshJobs(algos), 1000);
  } catch (err) {
    setError(box, err);
    clearTimeout(pollTimer);
    pollTimer = setTimeout(() => refreshJobs(algos), 3000);
  }
}

async function main() {
  if (!sessionId) { app.replaceChildren(stateBox("No session id in the address.", "error-state")); return; }
  let summary, algos;
  try {
    [summary, algos] = await Promise.all([api(`/sessions/${sessionId}/summary`), algorithms()]);
  } catch (err) {
    app.replaceChildren(h("h1", {}, `Session ${sessionId}`), stateBox(err.status === 404 ? `There is no session ${sessionId}.` : err.message, "error-state"));
    app.dataset.ready = "error";
    return;
  }
  const s = summary.session;
  document.title = `${s.name} · ArmCal`;
  const cableOrPos = s.measurement === "cable" ? "cable length per point"
    : s.measurement === "pose" ? "measured pose per point: position [mm] and orientation rx, ry, rz [deg]"
      : s.targets ? `measured position of each target (${s.targets.join(", ")}) per point` : "measured position per point";
  const toolNote = s.targets ? "Base frame, nominal model with each target's tool point (given, or guessed from the data). Drag to rotate."
    : "Base frame, nominal model with the tool guess. Drag to rotate.";
  app.replaceChildren(
    h("p", { class: "crumbs" }, h("a", { href: "/" }, "Sessions"), " / session ", s.id),
    h("h1", {}, s.name),
    h("div", { class: "grid" }, summaryCard(summary),
      h("section", { class: "card", "aria-labelledby": "pos-h" }, h("h2", { id: "pos-h" }, "Nominal tool positions"),
        h("p", { class: "small muted", style: "margin:0" }, s.measurement === "cable" ? "Base frame, nominal model with the tool guess; colour: measured cable length L [mm]. Drag to rotate." : toolNote),
        plotBox("plot-positions", "3-D scatter of the nominal tool positions", { tall: true }))),
    h("section", { class: "card", "aria-labelledby": "meas-h" }, h("h2", { id: "meas-h" }, cableOrPos[0].toUpperCase() + cableOrPos.slice(1)),
      plotBox("plot-measurements", cableOrPos, { tall: !!s.targets || s.measurement === "pose" })),
    calibrateForm(s, algos, () => refreshJobs(algos)),
    h("section", { class: "card", "aria-labelledby": "runs-h" },
      h("div", { class: "toolbar" }, h("h2", { id: "runs-h", style: "margin:0" }, "Runs"),
        h("a", { class: "button secondary", id: "compare-session", hidden: true, href: "#" }, "Compare")),
      h("div", { id: "jobs" }, stateBox("Loading runs…"))),
    planCard(s),
    deleteCard(s));
  app.dataset.ready = "true";
  renderPlot(document.getElementById("plot-positions"), `/sessions/${sessionId}/plots/positions`);
  renderPlot(document.getElementById("plot-measurements"), `/sessions/${sessionId}/plots/measurements`);
  refreshJobs(algos);
}

main();
