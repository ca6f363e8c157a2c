// Several targets and pose data: the job page's per-target and orientation accuracy, the
// compare page's verdict per target. Values in mm (orientation in deg).
import { h, numCell } from "./common.js";

const METRICS = [["rmse", "RMSE"], ["mean_abs", "Std (mean abs)"], ["max", "Max"]];

/** Plot cards the job page adds for a result with several targets or an orientation. */
export function targetPlots(result) {
  const plots = [];
  if (result.targets) plots.push(["targets", `Error per point of each target (${Object.keys(result.targets).join(", ")}), before vs after (test points ◇)`, true]);
  if (result.orientation) plots.push(["orientation", "Flange orientation error per point, before vs after (test points ◇)"]);
  return plots;
}

function rowsOf(label, byStage, digits, data) {
  const split = byStage.after.test?.rmse != null ? "test" : "train";
  return ["before", "after"].map((stage) => {
    const m = byStage[stage][split] || {};
    return h("tr", { dataset: { ...data, stage, split } },
      h("th", { scope: "row" }, label), h("td", {}, `${stage === "before" ? "before (nominal)" : "after (calibrated)"}, ${split}`),
      METRICS.map(([k]) => numCell(m[k], digits, { dataset: { metric: k, value: m[k] ?? "" } })));
  });
}

/** The per-target and orientation accuracy table, or null for one target without orientation. */
export function targetsCard(result) {
  if (!result.targets && !result.orientation) return null;
  const rows = [];
  for (const [name, byStage] of Object.entries(result.targets || {})) rows.push(...rowsOf(name, byStage, 4, { target: name }));
  const angles = result.orientation ? rowsOf("flange orientation [deg]", result.orientation, 4, { target: "orientation" }) : [];
  return h("section", { class: "card", "aria-labelledby": "tgt-h" }, h("h2", { id: "tgt-h" }, "Accuracy per target"),
    h("p", { class: "small muted" }, "The accuracy table above pools every target's readings; here each target alone (mm) and the flange orientation (deg: pose data, or the frame of three or more targets)."),
    h("div", { class: "table-wrap" }, h("table", { id: "targets-table" },
      h("thead", {}, h("tr", {}, h("th", { scope: "col" }, "target"), h("th", { scope: "col" }, "model"),
        METRICS.map(([, t]) => h("th", { class: "num", scope: "col" }, t)))),
      h("tbody", {}, rows, angles))));
}

function verdictRow(label, v, data) {
  const ids = Object.keys(v.test_rmse);
  return h("tr", { dataset: { ...data, verdict: v.verdict ?? "", leader: v.leader_job_id ?? "" } },
    h("th", { scope: "row" }, label),
    ids.map((id) => numCell(v.test_rmse[id], 4, { dataset: { jobId: id, value: v.test_rmse[id] },
      class: `num${Number(id) === v.leader_job_id ? " best" : ""}` })),
    h("td", {}, v.leader_job_id == null ? "—" : `job ${v.leader_job_id}: ${v.verdict}` +
      (v.verdict === "tied" ? ` (with ${v.tied_job_ids.filter((k) => k !== v.leader_job_id).join(", ")})` : "")));
}

/** The compare page's per-target verdicts (test RMSE per job, leader, best or tied), or null. */
export function targetsVerdicts(data) {
  if (!data.targets && !data.orientation) return null;
  const first = data.orientation || Object.values(data.targets)[0];
  const ids = Object.keys(first.test_rmse);
  return h("section", { class: "card", "aria-labelledby": "cmp-tgt-h" }, h("h2", { id: "cmp-tgt-h" }, "Per target"),
    h("p", { class: "small muted" }, "Test RMSE after calibration of each target (mm; orientation deg), paired over the same test poses; the verdict as in Table II."),
    h("div", { class: "table-wrap" }, h("table", { id: "compare-targets" },
      h("thead", {}, h("tr", {}, h("th", { scope: "col" }, "target"), ids.map((id) => h("th", { class: "num", scope: "col" }, `job ${id}`)),
        h("th", { scope: "col" }, "leader"))),
      h("tbody", {}, Object.entries(data.targets || {}).map(([name, v]) => verdictRow(name, v, { target: name })),
        data.orientation ? verdictRow("flange orientation [deg]", data.orientation, { target: "orientation" }) : null))),
    h("p", { class: "small muted" }, `Pooled over every target: ${data.leader_job_id == null ? "no verdict" : `job ${data.leader_job_id}, ${data.verdict}`}.`));
}
