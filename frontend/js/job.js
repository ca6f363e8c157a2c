// "/jobs/{id}": live progress over SSE, then the result (metrics, plots, parameters, downloads).
import { api, fmt, fmtDate, h, badge, stateBox, algorithms, methodLabel, renderPlot, plotCard, idFromPath,
  FINAL, numCell, download } from "./common.js";
import { validationCard } from "./validations.js";
import { programFilterCard } from "./program_filter.js";
import { targetPlots, targetsCard } from "./targets.js";
import { diagnosticsCard, renderDiagnostics, renderTruth, truthCard } from "./diagnostics.js";

const app = document.getElementById("app");
const jobId = idFromPath();
const METRICS = [["rmse", "RMSE"], ["mean_abs", "Std (mean abs)"], ["max", "Max"], ["sd", "sd"]];

function header(job, session, algos) {
  return [
    h("p", { class: "crumbs" }, h("a", { href: "/" }, "Sessions"), " / ",
      h("a", { href: `/sessions/${job.session_id}`, id: "session-link" }, session ? session.name : `session ${job.session_id}`), " / job ", job.id),
    h("h1", {}, "Job ", job.id, ": ", methodLabel(job.algorithm, algos), " ", h("span", { id: "job-status" }, badge(job.status))),
    h("p", { class: "muted small" }, algos[job.algorithm]?.description || "",
      ` · seed ${job.seed} · test fraction ${job.test_fraction}`,
      Object.keys(job.options || {}).length ? ` · options ${JSON.stringify(job.options)}` : " · default options",
      ` · created ${fmtDate(job.created_at)}`)];
}

function progressCard(job) {
  return h("section", { class: "card", id: "progress-card", "aria-labelledby": "prog-h" },
    h("h2", { id: "prog-h" }, "Progress"),
    h("label", { for: "progress", class: "small", id: "progress-label" }, `${job.message || job.status} (${Math.round(job.progress)} %)`),
    h("progress", { id: "progress", max: "100", value: String(job.progress) }),
    h("p", { class: "small muted", id: "progress-eta", "aria-live": "off" }, ""),
    h("div", { class: "toolbar", style: "margin-top:.6rem" },
      h("button", { type: "button", class: "secondary", id: "cancel", onclick: cancel }, "Cancel run")),
    h("div", { class: "log", id: "log", role: "log", "aria-label": "messages of the method" }));
}

async function cancel() {
  const button = document.getElementById("cancel");
  button.disabled = true;
  try { await api(`/jobs/${jobId}/cancel`, { method: "POST" }); } catch (err) { logLine(`cancel: ${err.message}`); button.disabled = false; }
}

function logLine(text) {
  const log = document.getElementById("log");
  if (!log) return;
  log.append(text + "\n");
  while (log.childNodes.length > 400) log.firstChild.remove();
  log.scrollTop = log.scrollHeight;
}

/** 75 -> "1:15", 3700 -> "1:01:40". */
function clock(seconds) {
  const s = Math.max(0, Math.round(seconds));
  const [hh, mm, ss] = [Math.floor(s / 3600), Math.floor(s / 60) % 60, s % 60];
  const two = (v) => String(v).padStart(2, "0");
  return hh ? `${hh}:${two(mm)}:${two(ss)}` : `${mm}:${two(ss)}`;
}

/**
 * Elapsed time and ETA of the run, from the last progress event's fraction and the run's own
 * clock (elapsed_seconds, the server's), advanced by the page's clock between events:
 * time left = elapsed * (1 - fraction) / fraction. Redrawn every second, so it never freezes.
 */
const eta = { fraction: 0, elapsed: null, seen: 0, timer: null };

function drawEta() {
  const box = document.getElementById("progress-eta");
  if (!box || eta.elapsed === null) return;
  const elapsed = eta.elapsed + (performance.now() - eta.seen) / 1000;
  const f = eta.fraction;
  const known = f >= 0.01 && f < 1 && elapsed >= 1;
  const left = known ? elapsed * (1 - f) / f : null;
  box.textContent = `elapsed ${clock(elapsed)}` + (known ? ` · about ${clock(left)} left` : "");
  Object.assign(box.dataset, { elapsed: elapsed.toFixed(3), fraction: String(f), remaining: known ? left.toFixed(3) : "" });
}

function noteProgress(d) {
  if (typeof d.elapsed_seconds !== "number") return;
  Object.assign(eta, { fraction: d.progress / 100, elapsed: d.elapsed_seconds, seen: performance.now() });
  if (!eta.timer) eta.timer = setInterval(drawEta, 1000);
  drawEta();
}

function follow(job, onFinal) {
  const source = new EventSource(`/api/v1/jobs/${jobId}/events`);
  const update = (ev) => {
    const d = JSON.parse(ev.data);
    const bar = document.getElementById("progress");
    if (bar) bar.value = d.progress;
    const label = document.getElementById("progress-label");
    if (label) label.textContent = `${d.message || d.status} (${Math.round(d.progress)} %)`;
    document.getElementById("job-status").replaceChildren(badge(d.status));
    logLine(`${ev.type === "state" ? "[" + d.status + "] " : ""}${d.message}`);
    noteProgress(d);
    if (ev.type === "state" && FINAL.has(d.status)) { clearInterval(eta.timer); source.close(); onFinal(); }
  };
  source.addEventListener("state", update);
  source.addEventListener("progress", update);
  source.addEventListener("error", async () => {
    // the stream ended or the connection broke: look at the job itself
    try {
      const now = await api(`/jobs/${jobId}`);
      if (FINAL.has(now.status)) { source.close(); onFinal(); }
    } catch { source.close(); }
  });
}

function metricsTable(result) {
  const rows = [];
  for (const split of ["train", "test"]) {
    for (const stage of ["before", "after"]) {
      const m = result.metrics[stage][split];
      const n = split === "train" ? result.n_train : result.n_test;
      if (!m) continue;
      rows.push(h("tr", { class: stage === "after" ? "after" : null, dataset: { split, stage } },
        h("th", { scope: "row" }, `${split} (${n} points)`), h("td", {}, stage === "before" ? "before (nominal)" : "after (calibrated)"),
        METRICS.map(([k]) => numCell(m[k], 4, { dataset: { metric: k, value: m[k] ?? "" } }))));
    }
  }
  const region = result.region;
  const regionNote = region && typeof region.test_out_of_region === "number"
    ? h("p", { class: region.test_out_of_region ? "small result-note" : "small muted", id: "region-note",
      dataset: { outside: region.test_out_of_region } },
      region.test_out_of_region
        ? `${region.test_out_of_region} of the ${result.n_test} test points lie outside the calibrated region (a joint beyond its training range, or far from every training pose): there the model extrapolates.`
        : `All ${result.n_test} test points lie inside the calibrated region.`)
    : null;
  const ci = result.test_rmse_interval;
  const note = ci && ci.low !== null && ci.low !== undefined
    ? h("p", { class: "small", id: "test-interval", dataset: { low: ci.low, high: ci.high } },
      `Test RMSE ${fmt(ci.rmse, 4)} mm, 95 % bootstrap interval ${fmt(ci.low, 4)} – ${fmt(ci.high, 4)} mm ` +
      `(${ci.n_boot} resamples of the ${result.n_test} test points).`)
    : null;
  return h("div", {}, h("div", { class: "table-wrap" }, h("table", { id: "metrics-table" },
    h("caption", { class: "small muted", style: "text-align:left" }, "Std is the paper's name for the mean absolute error; sd is the true standard deviation. All in mm."),
    h("thead", {}, h("tr", {}, h("th", { scope: "col" }, "split"), h("th", { scope: "col" }, "model"),
      METRICS.map(([, t]) => h("th", { class: "num", scope: "col" }, `${t} [mm]`)))),
    h("tbody", {}, rows))), note, regionNote);
}

function groupsText(groups) {
  if (!Array.isArray(groups) || !groups.length) return "";
  return ` ${groups.length} groups of alike members (out-of-fold predictions within 0.3 of the error), one share each: ${groups.map((g) => g.join(", ")).join(" | ")}.`;
}

function screenedText(extra) {
  if (!Array.isArray(extra.screened_out) || !extra.screened_out.length) return "";
  return ` No fitted weight, only their share of the prior (out-of-fold error beyond ${fmt(extra.stack_screen, 1)} paired standard errors of the best member's): ${extra.screened_out.join(", ")}.`;
}

function membersTable(result) {
  const members = result.extra?.members;
  if (!Array.isArray(members) || !members.length) return null;
  return h("section", { class: "card", "aria-labelledby": "mem-h" }, h("h2", { id: "mem-h" }, "Ensemble members"),
    h("p", { class: "muted small", id: "members-note" }, `Weights fitted to ${result.extra.cv_folds}-fold ${result.extra.cv || "random"} out-of-fold predictions of the training set ` +
      `(${result.extra.combine})` +
      (result.extra.choice && result.extra.choice !== "stack"
        ? `: ${result.extra.choice} alone, clearly better out of fold than the stack`
        : typeof result.extra.shrinkage === "number"
          ? `, ${fmt(100 * result.extra.shrinkage, 0)} % of the fitted weights kept and the rest shared equally by the groups of alike members (share chosen by cross-validating the combiner)`
          : "") +
      `; out-of-fold RMSE of the combination ${fmt(result.extra.oof_rmse, 4)} mm.` + groupsText(result.extra.groups) + screenedText(result.extra)),
    h("div", { class: "table-wrap" }, h("table", { id: "members-table" },
      h("thead", {}, h("tr", {}, ["member", "weight", "out-of-fold RMSE [mm]", "fit [s]"]
        .map((t, i) => h("th", { scope: "col", class: i ? "num" : null }, t)))),
      h("tbody", {}, members.map((m) => h("tr", { dataset: { member: m.member } },
        h("td", {}, m.member), numCell(m.weight, 3), numCell(m.oof_rmse, 4), numCell(m.fit_seconds, 2)))))));
}

function infoList(result) {
  const idf = result.identifiability || {};
  return h("dl", { class: "kv", id: "fit-info" },
    h("dt", {}, "fit time"), h("dd", {}, `${fmt(result.fit_seconds, result.fit_seconds < 0.1 ? 4 : 2)} s`),
    h("dt", {}, "iterations"), h("dd", {}, result.iterations ?? "—"),
    h("dt", {}, "converged"), h("dd", {}, (result.converged ?? result.success) ? "yes" : "no", result.message ? ` — ${result.message}` : ""),
    h("dt", {}, "points"), h("dd", {}, `${result.n_train} train, ${result.n_test} test`),
    h("dt", {}, "condition number before the fit"), h("dd", { id: "condition-number", title: "unit-norm columns at the start point, where the identifiability check decides what to drop; the diagnostics give it at the estimate" }, fmt(result.condition_number, 1)),
    idf.rank !== undefined ? [h("dt", {}, "regressor rank"), h("dd", {}, idf.rank)] : null);
}

function parameterTable(result) {
  if (!result.parameters?.length) return h("p", { class: "muted" }, "This method does not change the kinematic parameters (it compensates the residual).");
  return h("div", { class: "table-wrap" }, h("table", { id: "parameters-table" },
    h("thead", {}, h("tr", {}, ["parameter", "unit", "nominal", "estimate", "deviation", "± sd"]
      .map((t, i) => h("th", { scope: "col", class: i >= 2 ? "num" : null }, t)))),
    h("caption", { class: "small muted", style: "text-align:left" }, "Values made up from the data (cable offset, multilaterated anchor, tracker frame) have no nominal: their start is shown, marked “start (fitted)”."),
    h("tbody", {}, result.parameters.map((p) => {
      const base = p.nominal ?? p.start;   // fitted starting values are no nominal values
      return h("tr", { dataset: { source: p.source || "nominal" } },
        h("td", {}, p.name), h("td", {}, p.unit),
        p.nominal == null ? h("td", { class: "num", dataset: { value: p.start ?? "" } }, `${fmt(p.start, 4)} `, h("span", { class: "muted small" }, "start (fitted)")) : numCell(p.nominal, 4),
        numCell(p.estimate, 4), numCell(base == null ? null : p.estimate - base, 4), numCell(p.std, 4));
    }))));
}

/** phys on several reflectors: the tool's tilt under its weight, w = A g_f (deg per unit of gravity in the flange frame). */
function tiltCard(result) {
  const t = result.tool_tilt;
  if (!t?.values) return null;
  const axes = ["x", "y", "z"];
  return h("section", { class: "card", "aria-labelledby": "tilt-h" }, h("h2", { id: "tilt-h" }, "Tool tilt under its weight"),
    h("p", { class: "muted small" }, "The tool turns about the flange by w = A g_f, g_f the direction of gravity in the flange frame; " +
      "several reflectors see it as the rotation of their triad. Entries in deg per unit of g_f (± sd); an entry the data cannot separate is 0."),
    h("div", { class: "table-wrap" }, h("table", { id: "tilt-table" },
      h("thead", {}, h("tr", {}, h("th", { scope: "col" }, "tilt about"), axes.map((a) => h("th", { scope: "col", class: "num" }, `per g along flange ${a}`)))),
      h("tbody", {}, axes.map((a, i) => h("tr", { dataset: { axis: a } }, h("td", {}, `flange ${a}`),
        axes.map((_, j) => h("td", { class: "num", dataset: { name: t.names[3 * i + j], value: t.values[3 * i + j] } },
          `${fmt(t.values[3 * i + j], 4)} ± ${fmt(t.std[3 * i + j], 4)}`))))))));
}

function warningsCard(result) {
  // the run succeeded with warnings: implausible estimates or no convergence (calib_core.plausibility)
  if (!result.warnings?.length) return null;
  return h("section", { class: "card warning-card", id: "run-warnings", role: "alert", "aria-labelledby": "warn-h" },
    h("h2", { id: "warn-h" }, `Succeeded with ${result.warnings.length} warning${result.warnings.length > 1 ? "s" : ""}`),
    h("p", { class: "small" }, "The fit finished but its result is not plausible as it stands; check before using it."),
    h("ul", {}, result.warnings.map((w) => h("li", { dataset: { check: w.check } }, h("strong", {}, w.check), `: ${w.message}`))));
}

function droppedList(result) {
  if (!result.dropped?.length) return h("p", { class: "muted", id: "dropped" }, "No parameter was dropped.");
  return h("ul", { id: "dropped" }, result.dropped.map((d) => h("li", {}, h("strong", {}, d.name), `: ${d.reason}`)));
}

const GEOMETRY = { fitted: "the geometry fitted to the whole model's own predictions (training poses and a dense sample of the calibrated region)",
  lm: "lm's geometry of the training rows (closer to them than the geometry fitted to the model's predictions)",
  "geometric part": "the method's geometric part (a model file written before ArmCal chose the exported geometry)" };

/** Which geometry the URDF and DH table hold, with its test RMSE beside the method's and lm's. */
async function showExportGeometry(box, job, algos) {
  let g;
  try { g = await api(`/jobs/${jobId}/export-geometry`); } catch (err) { box.replaceChildren(h("p", { class: "small error" }, err.message)); return; }
  box.dataset.source = g.source;
  if (g.source === "method") { box.replaceChildren(); box.dataset.ready = "true"; return; }
  const t = g.test_rmse;
  const kind = algos[job.algorithm]?.kind || "non-geometric";
  box.replaceChildren(h("div", { class: "small result-note", id: "export-note" },
    h("p", {}, `${job.algorithm} is ${/^[aeiou]/.test(kind) ? "an" : "a"} ${kind} method: its correction is not all geometric. `, "The URDF and the DH table hold ", h("strong", {}, GEOMETRY[g.source] || g.source), "."),
    h("p", {}, "Test RMSE: this geometry ", h("strong", { dataset: { metric: "export", value: t.export ?? "" } }, `${fmt(t.export, 4)} mm`),
      ", the whole model ", h("span", { dataset: { metric: "method", value: t.method ?? "" } }, `${fmt(t.method, 4)} mm`),
      ", lm's geometry ", h("span", { dataset: { metric: "lm", value: t.lm ?? "" } }, `${fmt(t.lm, 4)} mm`),
      " (the sensor set-up registered on the training rows)."),
    g.left_out.length ? h("p", {}, "Left out: ", g.left_out.join("; "), ". The model file keeps everything.") : null));
  box.dataset.ready = "true";
}

async function showResult(job, algos) {
  const box = document.getElementById("result");
  box.replaceChildren(stateBox("Loading the result…"));
  // the per-point figure is fetched at once, alongside the result (large sessions: the slow part)
  const errorsFigure = api(`/jobs/${jobId}/plots/errors`);
  errorsFigure.catch(() => {});
  let result;
  try { result = await api(`/jobs/${jobId}/result?points=false`); } catch (err) { box.replaceChildren(stateBox(err.message, "error-state")); return; }
  const isEnsemble = Array.isArray(result.ensemble_rounds);
  const plots = [["errors", "Error per point, before vs after (test points ◇)", true], ["ecdf", "ECDF of |error|"],
    ["histogram", "Error histogram, before vs after (test points)"], ["parameters", "Identified parameter deviations ± 1 sd"],
    ["workspace", "Error after calibration over the workspace (calibrated tool points, base frame)", true]];
  if (isEnsemble) plots.splice(1, 0, ["rounds", "Ensemble accuracy per round (paper Fig. 2)"]);
  plots.splice(1, 0, ...targetPlots(result));
  box.replaceChildren(
    warningsCard(result) || "",
    h("section", { class: "card", "aria-labelledby": "met-h" }, h("h2", { id: "met-h" }, "Accuracy"), metricsTable(result)),
    targetsCard(result) || "",
    h("div", { class: "grid", style: "margin-bottom:1rem" },
      h("section", { class: "card", "aria-labelledby": "fit-h" }, h("h2", { id: "fit-h" }, "Fit"), infoList(result),
        h("h3", {}, "Downloads"),
        h("div", { class: "toolbar", id: "downloads" },
          download(`/api/v1/jobs/${jobId}/model`, "Model file (ArmCal JSON)"),
          download(`/api/v1/jobs/${jobId}/export?format=urdf`, "URDF"),
          download(`/api/v1/jobs/${jobId}/export?format=dh-csv`, "DH table (CSV)"),
          download(`/api/v1/jobs/${jobId}/export?format=json`, "Robot file with estimates (JSON)"),
          download(`/api/v1/jobs/${jobId}/export?format=csv`, "Parameters (CSV)"),
          download(`/api/v1/jobs/${jobId}/residuals.csv`, "Residuals (CSV)")),
        h("div", { id: "export-geometry" }),
        h("p", {}, h("a", { class: "button", href: `/jobs/${jobId}/compensate`, id: "compensate-link" }, "Compensate target points…"))),
      h("section", { class: "card", "aria-labelledby": "drop-h" },
        h("h2", { id: "drop-h" }, "Dropped parameters"),
        h("p", { class: "muted small" }, "Not identifiable from this data; kept at their nominal values."), droppedList(result))),
    ...plots.map(([kind, title, tall]) => plotCard(`plot-${kind}`, title, { tall })),
    membersTable(result) || "",     // replaceChildren would show a null as the text "null"
    h("section", { class: "card", "aria-labelledby": "par-h" }, h("h2", { id: "par-h" }, "Parameters"), parameterTable(result)),
    tiltCard(result) || "",
    diagnosticsCard(result) || "",
    validationCard(job),
    programFilterCard(job));
  box.dataset.ready = "true";
  showExportGeometry(document.getElementById("export-geometry"), job, algos);
  const truth = truthCard(jobId, job.session_id).then((card) => { if (card) box.append(card); return card; }).catch(() => null);
  // the per-point plot first, the others after it so they do not delay it
  await renderPlot(document.getElementById("plot-errors"), `/jobs/${jobId}/plots/errors`, { figure: errorsFigure });
  await Promise.all(plots.filter(([kind]) => kind !== "errors")
    .map(([kind]) => renderPlot(document.getElementById(`plot-${kind}`), `/jobs/${jobId}/plots/${kind}`)));
  box.dataset.plotsDone = "true";
  await renderDiagnostics(jobId);
  if (await truth) await renderTruth(jobId);
  box.dataset.diagnosticsDone = "true";
}

function showFailure(job) {
  document.getElementById("result").replaceChildren(h("section", { class: "card" },
    h("h2", {}, job.status === "failed" ? "The run failed" : "The run was cancelled"),
    h("div", { class: "error", id: "job-error", role: "alert" }, job.error || job.message || job.status),
    job.attempts > 1 ? h("p", { class: "muted small" }, `${job.attempts} attempts`) : null));
}

async function finished(algos) {
  clearInterval(eta.timer);
  const job = await api(`/jobs/${jobId}`);
  document.getElementById("job-status").replaceChildren(badge(job.status));
  document.getElementById("progress-card")?.remove();
  app.dataset.status = job.status;
  if (job.status === "succeeded") await showResult(job, algos);
  else showFailure(job);
}

async function main() {
  if (!jobId) { app.replaceChildren(stateBox("No job id in the address.", "error-state")); return; }
  let job, algos;
  try {
    [job, algos] = await Promise.all([api(`/jobs/${jobId}`), algorithms()]);
  } catch (err) {
    app.replaceChildren(h("h1", {}, `Job ${jobId}`), stateBox(err.status === 404 ? `There is no job ${jobId}.` : err.message, "error-state"));
    app.dataset.ready = "error";
    return;
  }
  document.title = `Job ${job.id} (${job.algorithm}) · ArmCal`;
  app.replaceChildren(...header(job, null, algos), h("div", { id: "result" }));
  api(`/sessions/${job.session_id}`).then((s) => { document.getElementById("session-link").textContent = s.name; }).catch(() => {});
  app.dataset.ready = "true";
  app.dataset.status = job.status;
  if (FINAL.has(job.status)) { await finished(algos); return; }
  app.insertBefore(progressCard(job), document.getElementById("result"));
  follow(job, () => finished(algos));
}

main();
