// "/jobs/{id}/compensate": upload target points, get the joint commands of the calibrated robot.
import { api, postJSON, fmt, h, stateBox, algorithms, methodLabel } from "./common.js";

const app = document.getElementById("app");
const jobId = Number(location.pathname.split("/").filter(Boolean)[1]) || null;
// the targets are the nominal IRB120's tool points (tool 0,0,118 mm) of the joints beside them
const EXAMPLE = "x,y,z,q1,q2,q3,q4,q5,q6\n466.897,0,381.67,0,20,-10,0,60,0\n406.251,-263.822,233.679,-33,35,-5,0,50,0\n";
const FLAG_TEXT = { large_change: "large change", nominal_miss: "nominal misses", at_limit: "at limit", not_converged: "not converged",
  out_of_region: "outside the calibrated region" };

function field(label, control, hint) {
  return h("div", { class: "field" }, h("label", { for: control.id }, label), control,
    hint ? h("span", { class: "hint" }, hint) : null);
}

function select(id, options) {
  return h("select", { id, name: id }, options.map(([v, t]) => h("option", { value: v }, t)));
}

function resultTable(out) {
  const nj = out.rows[0].joints_deg.length;
  return h("div", { class: "table-wrap" }, h("table", { id: "commands-table" },
    h("thead", {}, h("tr", {}, h("th", { scope: "col", class: "num" }, "#"),
      h("th", { scope: "col", class: "num" }, "predicted error [mm]"), h("th", { scope: "col" }, "flags"),
      h("th", { scope: "col", class: "num" }, "nominal error [mm]"),
      ["x", "y", "z"].map((c) => h("th", { scope: "col", class: "num" }, `${c} [mm]`)),
      [...Array(nj).keys()].map((j) => h("th", { scope: "col", class: "num" }, `q${j + 1} [deg]`)),
      [...Array(nj).keys()].map((j) => h("th", { scope: "col", class: "num" }, `Δq${j + 1} [deg]`)))),
    h("tbody", {}, out.rows.map((r, i) => h("tr", { dataset: { row: i + 1, error: r.predicted_error_mm, flags: r.flags.join(" ") } },
      h("td", { class: "num" }, i + 1),
      h("td", { class: "num", dataset: { metric: "error" } }, fmt(r.predicted_error_mm, 6)),
      h("td", {}, r.flags.length ? r.flags.map((f) => h("span", { class: "badge failed", dataset: { flag: f } }, FLAG_TEXT[f] || f)) : "—"),
      h("td", { class: "num", dataset: { metric: "nominal-error" } }, fmt(r.nominal_error_mm, 4)),
      r.target.map((v) => h("td", { class: "num" }, fmt(v, 3))),
      r.joints_deg.map((v) => h("td", { class: "num" }, fmt(v, 4))),
      r.change_deg.map((v) => h("td", { class: "num" }, fmt(v, 4))))))));
}

async function main() {
  if (!jobId) { app.replaceChildren(stateBox("No job id in the address.", "error-state")); return; }
  let job, algos;
  try { [job, algos] = await Promise.all([api(`/jobs/${jobId}`), algorithms()]); } catch (err) {
    app.replaceChildren(h("h1", {}, `Job ${jobId}`), stateBox(err.status === 404 ? `There is no job ${jobId}.` : err.message, "error-state"));
    app.dataset.ready = "error";
    return;
  }
  document.title = `Compensate with job ${job.id} · ArmCal`;
  const file = h("input", { type: "file", id: "targets-file", accept: ".csv,text/csv", "aria-describedby": "targets-hint" });
  const text = h("textarea", { id: "targets-text", rows: 6, style: "width:100%;font-family:ui-monospace,monospace",
    placeholder: EXAMPLE, "aria-describedby": "targets-hint" });
  file.addEventListener("change", async () => { if (file.files[0]) text.value = await file.files[0].text(); });
  const error = h("div", { class: "error", id: "compensate-error", role: "alert" });
  const out = h("div", { id: "compensation" });
  const example = URL.createObjectURL(new Blob([EXAMPLE], { type: "text/csv" }));
  const angle = select("angle_unit", [["deg", "deg"], ["rad", "rad"]]);
  const length = select("length_unit", [["mm", "mm"], ["m", "m"]]);
  const damping = h("input", { type: "number", id: "damping", value: "1", min: "0.001", step: "any" });
  const maxChange = h("input", { type: "number", id: "max_change_deg", value: "1", min: "0.001", step: "any" });
  const tolerance = h("input", { type: "number", id: "nominal_tolerance_mm", value: "3", min: "0.001", step: "any" });
  const startPose = h("input", { type: "text", id: "start", placeholder: "0,0,0,0,0,0", inputmode: "decimal" });
  const button = h("button", { type: "submit", id: "compensate-button" }, "Compute joint commands");
  const form = h("form", { id: "compensate-form", novalidate: true },
    h("div", { class: "dropzone" }, h("label", { for: "targets-file" }, h("strong", {}, "Targets file"), " (CSV): "), file,
      h("div", { class: "hint small muted", id: "targets-hint" },
        "Header x,y,z (robot base frame), optionally q1..q6: the nominal joint solution of each target, where the search starts; without them the nominal robot's inverse kinematics gives them. ",
        h("a", { href: example, download: "targets-example.csv", id: "targets-template" }, "Example file"))),
    h("div", { class: "field", style: "margin-top:.6rem" }, h("label", { for: "targets-text" }, "or paste the table"), text),
    h("div", { class: "row", style: "margin-top:.6rem" }, field("Angle unit", angle), field("Length unit", length),
      field("Damping λ [mm]", damping, "damped least squares; larger is steadier near singular poses"),
      field("Flag a change above [deg]", maxChange), field("Flag a nominal miss above [mm]", tolerance),
      field("Start pose (without q1..q6)", startPose, "q1..q6 the nominal inverse kinematics starts from and prefers; empty: the zero pose"),
      button),
    error);
  form.addEventListener("submit", async (e) => {
    e.preventDefault();
    error.textContent = "";
    if (!text.value.trim()) { error.textContent = "Choose a targets file or paste the table."; return; }
    button.disabled = true;
    out.dataset.ready = "false";
    try {
      const body = { csv: text.value, angle_unit: angle.value, length_unit: length.value, damping: Number(damping.value),
        max_change_deg: Number(maxChange.value), nominal_tolerance_mm: Number(tolerance.value) };
      if (startPose.value.trim()) body.start = startPose.value.split(",").map(Number);
      const r = await postJSON(`/jobs/${jobId}/compensate`, body);
      const sm = r.summary;
      const href = URL.createObjectURL(new Blob([r.csv], { type: "text/csv" }));
      out.replaceChildren(h("section", { class: "card", "aria-labelledby": "cmd-h" },
        h("h2", { id: "cmd-h" }, "Joint commands"),
        h("p", { id: "compensation-summary" }, `${r.rows.length} targets (${sm.nominal} nominal solutions) · largest remaining predicted error `,
          h("strong", { dataset: { value: r.max_error_mm } }, `${fmt(r.max_error_mm, 6)} mm`), ` · ${r.iterations} iterations`),
        h("ul", { id: "compensation-flags" },
          h("li", { dataset: { flag: "large_change", count: sm.large_change } }, `${sm.large_change} change a joint by more than ${sm.max_change_deg}° from the nominal solution`),
          h("li", { dataset: { flag: "nominal_miss", count: sm.nominal_miss } }, `${sm.nominal_miss} nominal solutions miss their target on the nominal robot by more than ${sm.nominal_tolerance_mm} mm`),
          h("li", { dataset: { flag: "at_limit", count: sm.at_limit } }, `${sm.at_limit} need a joint at its limit`),
          h("li", { dataset: { flag: "not_converged", count: sm.not_converged } }, `${sm.not_converged} did not converge (remaining predicted error above ${sm.converged_mm} mm)`),
          h("li", { dataset: { flag: "out_of_region", count: sm.out_of_region } }, sm.region_known
            ? `${sm.out_of_region} commands lie outside the calibrated region (the calibration was not measured there)`
            : "the model file has no calibrated region (older file): not checked")),
        r.prediction !== "full" ? h("p", { class: "small result-note" },
          "This cable model's non-geometric correction acts on cable lengths, not on points: the commands use its calibrated geometry.") : null,
        h("div", { class: "toolbar" }, h("a", { class: "button", href, download: `job${jobId}-joint-commands.csv`, id: "commands-download" },
          "Download joint commands (CSV)")),
        resultTable(r)));
      out.dataset.ready = "true";
    } catch (err) {
      error.textContent = err.message;
      out.dataset.ready = "error";
    } finally { button.disabled = false; }
  });
  app.replaceChildren(
    h("p", { class: "crumbs" }, h("a", { href: "/" }, "Sessions"), " / ",
      h("a", { href: `/sessions/${job.session_id}` }, `session ${job.session_id}`), " / ", h("a", { href: `/jobs/${job.id}` }, `job ${job.id}`), " / compensate"),
    h("h1", {}, "Compensate with job ", job.id, ": ", methodLabel(job.algorithm, algos)),
    h("p", { class: "muted small" }, "For each target point, the joint command whose calibrated prediction reaches it (within the joint limits), and the error the model still predicts there."),
    job.status !== "succeeded" ? stateBox(`Job ${job.id} is ${job.status}: a model exists once it has succeeded.`, "error-state")
      : h("section", { class: "card", "aria-labelledby": "tg-h" }, h("h2", { id: "tg-h" }, "Targets"), form),
    out);
  app.dataset.ready = "true";
}

main();
