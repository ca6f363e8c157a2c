// Job page: identifiability diagnostics (warnings, observability indices, correlated pairs,
// variance inflation, correlation heatmap) and, for simulated sessions, estimate against truth.
import { api, fmt, h, numCell, plotBox, renderPlot } from "./common.js";

const INDICES = [["O1", "O1 (D-optimality, per reading)"], ["O2", "O2 (inverse condition)"],
  ["O3", "O3 (smallest singular value)"], ["O4", "O4 (noise amplification)"], ["O5", "O5"],
  ["condition_number_unit_columns", "condition number at the estimate (unit columns)"]];

function indicesTable(ix) {
  return h("table", { id: "indices-table" },
    h("caption", { class: "small muted", style: "text-align:left" }, "Of the scaled regressor (mm per typical parameter error) at the estimate."),
    h("tbody", {}, INDICES.map(([k, label]) => h("tr", {}, h("th", { scope: "row" }, label),
      numCell(ix[k], 4, { dataset: { index: k, value: ix[k] ?? "" } })))));
}

function pairsList(d) {
  if (!d.correlated_pairs.length) return h("p", { class: "muted", id: "correlated-pairs" }, `No pair of estimates beyond |r| ${d.correlation_limit}.`);
  return h("ul", { id: "correlated-pairs" }, d.correlated_pairs.map((p) => h("li", { dataset: { a: p.a, b: p.b } },
    h("strong", {}, `${p.a} – ${p.b}`), ` r = ${fmt(p.r, 3)}`,
    typeof p.r_pose_clustered === "number"
      ? h("span", { class: "pose-clustered", title: "the correlation when a pose's readings share their error (sandwich of the fit's residuals)" },
        ` (pose-clustered ${fmt(p.r_pose_clustered, 3)})`)
      : null,
    `: ${p.advice}`)));
}

function vifTable(d) {
  const order = d.names.map((n, i) => [n, d.vif[i]]).sort((a, b) => (b[1] ?? 0) - (a[1] ?? 0));
  return h("div", { class: "table-wrap", style: "max-height:22rem;overflow:auto" }, h("table", { id: "vif-table" },
    h("thead", {}, h("tr", {}, h("th", { scope: "col" }, "parameter"), h("th", { scope: "col", class: "num" }, "variance inflation"))),
    h("tbody", {}, order.map(([n, v]) => h("tr", { class: v > 10 ? "warn" : null }, h("td", {}, n), numCell(v, 1))))));
}

/** The diagnostics card of a result (its heatmap is drawn by renderDiagnostics). */
export function diagnosticsCard(result) {
  const d = result.diagnostics;
  if (!d || !d.names?.length) return null;
  return h("section", { class: "card", id: "diagnostics", "aria-labelledby": "diag-h" },
    h("h2", { id: "diag-h" }, "Identifiability diagnostics"),
    d.warnings.length ? h("ul", { class: "error", id: "diagnostic-warnings", role: "alert" }, d.warnings.map((w) => h("li", {}, w)))
      : h("p", { class: "muted", id: "diagnostic-warnings" }, `Well conditioned (condition number at the estimate ${fmt(d.indices.condition_number_unit_columns, 1)} ≤ ${d.condition_limit}).`),
    h("div", { class: "grid" },
      h("div", {}, h("h3", {}, "Observability indices"), indicesTable(d.indices)),
      h("div", {}, h("h3", {}, "Variance inflation"), vifTable(d))),
    h("h3", {}, `Correlated estimates (|r| > ${d.correlation_limit})`), pairsList(d),
    h("h3", {}, "Correlation matrix of the estimates"),
    plotBox("plot-correlation", "heatmap of the correlation matrix of the estimates", { tall: true }));
}

export function renderDiagnostics(jobId) {
  const box = document.getElementById("plot-correlation");
  return box ? renderPlot(box, `/jobs/${jobId}/plots/correlation`) : Promise.resolve(null);
}

/** For a simulated session: a card with estimate against truth (nothing for other sessions). */
export async function truthCard(jobId, sessionId) {
  const sim = await api(`/sessions/${sessionId}/simulation`);
  if (!sim.simulated) return null;
  const t = await api(`/jobs/${jobId}/truth`);
  const tp = t.tool_points;
  const card = h("section", { class: "card", id: "truth", "aria-labelledby": "truth-h" },
    h("h2", { id: "truth-h" }, `Estimate against truth (simulated: ${t.preset}, seed ${t.seed})`),
    h("p", { class: "small muted" }, t.kinematics_comparable
      ? "The truth has the fitted model's parameters; dropped parameters are shown greyed."
      : `The truth is ${t.truth_robot}, the fit ${t.fitted_robot}: kinematic parameters differ in meaning, so they are compared through the tool points.`,
      " The setup values also absorb what the data cannot see (e.g. the anchor takes up d1 and theta1 when those are dropped), so they may differ from the truth by more than their sd."),
    h("table", { id: "truth-tool-points" },
      h("thead", {}, h("tr", {}, h("th", { scope: "col" }, "tool points vs truth (rigidly aligned)"), h("th", { class: "num", scope: "col" }, "RMS [mm]"), h("th", { class: "num", scope: "col" }, "max [mm]"))),
      h("tbody", {}, ["before", "after"].filter((s) => tp[s]).map((s) => h("tr", { dataset: { stage: s } },
        h("th", { scope: "row" }, s === "before" ? "nominal kinematics, tool guess" : "calibrated geometry"), numCell(tp[s].rmse, 4), numCell(tp[s].max, 4))))),
    h("div", { class: "table-wrap" }, h("table", { id: "truth-table" },
      h("thead", {}, h("tr", {}, ["parameter", "unit", "true", "estimate", "error", "± sd", "z"].map((x, i) => h("th", { scope: "col", class: i >= 2 ? "num" : null }, x)))),
      h("tbody", {}, t.parameters.map((p) => h("tr", { class: p.identified ? null : "muted" }, h("td", {}, p.name), h("td", {}, p.unit),
        numCell(p.true, 4), numCell(p.estimate, 4), numCell(p.error, 4), numCell(p.std, 4), numCell(p.z, 2)))))),
    plotBox("plot-truth", "estimate minus truth with one sd"));
  return card;
}

export function renderTruth(jobId) {
  const box = document.getElementById("plot-truth");
  return box ? renderPlot(box, `/jobs/${jobId}/truth/plot`) : Promise.resolve(null);
}
