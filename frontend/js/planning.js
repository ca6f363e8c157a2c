// Session page: "suggest N more poses" (POST /sessions/{id}/plan), indices of the plan against
// random poses, and the poses as a CSV download (q1..qn in degrees).
import { postJSON, fmt, h, numCell, setError, stateBox } from "./common.js";

const ROWS = [["O1", "O1 (D-optimality)"], ["O3", "O3 (smallest singular value)"], ["O4", "O4 (noise amplification)"],
  ["condition_number_unit_columns", "condition number (unit columns)"], ["mean_relative_sd", "mean predicted sd (noise × typical error)"]];

function poseCsv(joints) {
  const header = joints[0].map((_, j) => `q${j + 1}`).join(",");
  return [header, ...joints.map((row) => row.map((v) => v.toFixed(6)).join(","))].join("\n") + "\n";
}

/** What each planned pose reads (its information counts all of them). */
function readingsText(plan) {
  const per = `${plan.readings_per_pose} reading${plan.readings_per_pose > 1 ? "s" : ""} per pose`;
  if (plan.measurement === "pose") return `Pose data: ${per} (position and orientation, the orientation at ${fmt(plan.orientation_weight, 3)} mm per degree).`;
  if (plan.targets && plan.targets.length > 1) return `${plan.targets.length} targets (${plan.targets.join(", ")}): ${per}.`;
  return `${plan.measurement === "cable" ? "Cable" : "Position"} data: ${per}.`;
}

function field(id, label, input, hint) {
  return h("div", { class: "field" }, h("label", { for: id }, label), input, hint ? h("span", { class: "hint", id: `${id}-hint` }, hint) : null);
}

export function planCard(session) {
  const cable = session.measurement === "cable";
  const n = h("input", { type: "number", id: "plan-n", min: "1", max: "500", step: "1", value: "20", required: true });
  const floor = h("input", { type: "number", id: "plan-floor", step: "any", value: "80", "aria-describedby": "plan-floor-hint" });
  const criterion = h("select", { id: "plan-criterion", "aria-describedby": "plan-criterion-hint" },
    h("option", { value: "D", selected: true }, "D-optimal (= O1)"), h("option", { value: "A" }, "A-optimal (mean variance)"));
  const model = h("select", { id: "plan-model", "aria-describedby": "plan-model-hint" },
    h("option", { value: "physical", selected: true }, "physical (phys, em)"), h("option", { value: "geometric" }, "geometric (lm and the other methods)"));
  const lo = h("input", { type: "number", id: "plan-cable-lo", step: "any", value: "150" });
  const hi = h("input", { type: "number", id: "plan-cable-hi", step: "any", value: "1000" });
  const out = h("div", { id: "plan-result", "aria-live": "polite" });
  const button = h("button", { type: "submit", id: "plan-submit" }, "Suggest poses");
  const form = h("form", { id: "plan-form", novalidate: true },
    h("div", { class: "grid" },
      field("plan-n", "number of new poses", n),
      field("plan-floor", "floor height [mm]", floor, session.targets ? "every target's point stays above this base-frame height"
        : "the tool point stays above this base-frame height"),
      field("plan-criterion", "criterion", criterion, "D maximises log det of the information, A minimises the mean variance"),
      field("plan-model", "plan for the fit", model, "physical: also phys's gravity compliance and joint harmonics"),
      cable ? field("plan-cable-lo", "shortest cable [mm]", lo) : null,
      cable ? field("plan-cable-hi", "longest cable [mm]", hi) : null),
    h("div", { class: "toolbar" }, button));
  form.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    const body = { n: Number(n.value), floor: Number(floor.value), criterion: criterion.value, model: model.value };
    if (cable) body.cable_range = [Number(lo.value), Number(hi.value)];
    button.disabled = true;
    out.replaceChildren(stateBox("Planning…"));
    try {
      const plan = await postJSON(`/sessions/${session.id}/plan`, body);
      const csv = URL.createObjectURL(new Blob([poseCsv(plan.joints_deg)], { type: "text/csv" }));
      out.replaceChildren(
        h("p", { class: "small" }, `${plan.joints_deg.length} poses added to the ${plan.n_existing} measured ones, for ${plan.names.length} identified parameters; the random column adds as many random poses within the same limits.`),
        h("p", { class: "small", id: "plan-readings" }, readingsText(plan)),
        h("table", { id: "plan-indices" },
          h("thead", {}, h("tr", {}, h("th", { scope: "col" }, "index (session + new poses)"), h("th", { class: "num", scope: "col" }, "plan"), h("th", { class: "num", scope: "col" }, "random"))),
          h("tbody", {}, ROWS.map(([k, label]) => h("tr", { dataset: { index: k } }, h("th", { scope: "row" }, label),
            numCell(plan.plan[k], 4), numCell(plan.random[k], 4))))),
        h("div", { class: "toolbar", style: "margin-top:.6rem" },
          h("a", { class: "button secondary", id: "plan-download", href: csv, download: `session${session.id}-plan${plan.joints_deg.length}.csv` }, "Download poses (CSV, degrees)")));
      out.dataset.ready = "true";
    } catch (err) {
      setError(out, err);
      out.dataset.ready = "error";
    } finally {
      button.disabled = false;
    }
  });
  return h("section", { class: "card", id: "plan-card", "aria-labelledby": "plan-h" },
    h("h2", { id: "plan-h" }, "Suggest more poses"),
    h("p", { class: "small muted" }, `Poses inside the joint limits${cable ? ", the cable's range" : ""} and above the floor that determine the identified parameters best together with this session's poses. Measure them and upload the result as a new session.`),
    form, out);
}
