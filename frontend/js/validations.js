// The job page's "Validation" card: score the job's model on another session, list the validations,
// draw the chosen one's per-point figures.
import { api, postJSON, fmt, fmtDate, h, stateBox, renderPlot, plotBox, numCell } from "./common.js";

const METRICS = [["rmse", "RMSE"], ["mean_abs", "Std (mean abs)"], ["max", "Max"]];

/** "registered: 20.000° / 400.00 mm" or "kept" for a validation's sensor set-up. */
function setupText(reg) {
  if (!reg) return "—";
  if (reg.mode !== "registered") return "kept";
  const c = reg.change;
  return c.rotation_deg !== undefined
    ? `registered: ${fmt(c.rotation_deg, 3)}° / ${fmt(c.translation_norm_mm, 2)} mm`
    : `registered: anchor ${fmt(c.anchor_norm_mm, 2)} mm, offset ${fmt(c.offset_mm, 3)} mm`;
}

function validationsTable(rows, sessions, onPick) {
  if (!rows.length) return stateBox("No validation yet: choose a session above.");
  const name = Object.fromEntries(sessions.map((s) => [s.id, s.name]));
  return h("div", { class: "table-wrap" }, h("table", { id: "validations-table" },
    h("thead", {}, h("tr", {}, h("th", { scope: "col" }, "validation"), h("th", { scope: "col" }, "session"),
      METRICS.map(([, t]) => h("th", { scope: "col", class: "num" }, `${t} [mm]`)),
      h("th", { scope: "col", class: "num" }, "geometric RMSE [mm]"),
      h("th", { scope: "col", class: "num" }, "nominal RMSE [mm]"),
      h("th", { scope: "col" }, "sensor set-up (change)"), h("th", { scope: "col" }, "when"))),
    h("tbody", {}, rows.map((v) => {
      const m = v.data.metrics.all, g = v.data.geometric_metrics.all, b = v.data.baseline?.metrics?.all;
      const warnings = v.data.warnings || [];
      return h("tr", { dataset: { validationId: v.id, warnings: warnings.length } },
        h("td", {}, h("button", { type: "button", class: "secondary", onclick: () => onPick(v.id), "aria-label": `show validation ${v.id}` }, v.id),
          warnings.length ? h("span", { class: "badge cancelled", title: warnings.join("\n") }, " warning") : null),
        h("td", {}, h("a", { href: `/sessions/${v.session_id}` }, name[v.session_id] || `session ${v.session_id}`),
          h("span", { class: "small muted" }, ` (${v.data.n_points} points)`)),
        METRICS.map(([k]) => numCell(m[k], 4, { dataset: { metric: k, value: m[k] ?? "" } })),
        numCell(g.rmse, 4), numCell(b?.rmse, 4, { dataset: { metric: "nominal-rmse", value: b?.rmse ?? "" } }),
        h("td", { class: "small", dataset: { metric: "setup" } }, setupText(v.data.registration)),
        h("td", { class: "small" }, fmtDate(v.created_at)));
    }))));
}

/** What the chosen validation says beyond the table: the set-up, the nominal baseline, the warnings. */
function validationDetails(v) {
  const reg = v.data.registration, m = v.data.metrics.all, b = v.data.baseline?.metrics?.all;
  const items = [];
  if (reg?.mode === "registered") {
    const c = reg.change;
    const change = c.rotation_deg !== undefined
      ? `rotation ${fmt(c.rotation_deg, 4)}°, translation ${fmt(c.translation_norm_mm, 3)} mm (${c.translation_mm.map((x) => fmt(x, 2)).join(", ")})`
      : `anchor moved ${fmt(c.anchor_norm_mm, 3)} mm, cable offset ${fmt(c.offset_mm, 4)} mm`;
    items.push(h("li", { id: "validation-registration" }, `The ${reg.what} was registered on this session (${reg.dof} DoF, the calibrated robot untouched): `,
      `residual RMSE ${fmt(reg.residual_rmse_mm, 4)} mm; change from the stored set-up: ${change}.`));
  } else if (reg) {
    items.push(h("li", { id: "validation-registration" }, `The stored ${reg.what} was kept.`));
  }
  if (b) items.push(h("li", { id: "validation-baseline" }, `Nominal robot (its own set-up registered on this session): RMSE `,
    h("strong", { dataset: { value: b.rmse } }, `${fmt(b.rmse, 4)} mm`), `, against ${fmt(m.rmse, 4)} mm for the model.`));
  const warnings = (v.data.warnings || []).map((w) => h("li", { class: "error" }, `Warning: ${w}`));
  return h("ul", { id: "validation-details", dataset: { validationId: v.id } }, ...items, ...warnings);
}

export function validationCard(job) {
  const select = h("select", { id: "validate-session" });
  const status = h("div", { class: "error", id: "validate-error", role: "alert" });
  const list = h("div", { id: "validations" }, stateBox("Loading validations…"));
  const figures = h("div", { id: "validation-plots" });
  let sessions = [], rows = [];
  const show = async (id) => {
    const v = rows.find((r) => r.id === id);
    figures.replaceChildren(
      v ? validationDetails(v) : "",
      h("h3", {}, `Validation ${id}: error per point`), plotBox("plot-validation-errors", `validation ${id} errors`),
      h("h3", {}, `Validation ${id}: error over the workspace`), plotBox("plot-validation-workspace", `validation ${id} workspace`, { tall: true }));
    figures.dataset.validationId = id;
    await Promise.all(["errors", "workspace"].map((kind) =>
      renderPlot(document.getElementById(`plot-validation-${kind}`), `/jobs/${job.id}/validations/${id}/plots/${kind}`)));
  };
  const refresh = async (pick) => {
    rows = (await api(`/jobs/${job.id}/validations`)).data;
    list.replaceChildren(validationsTable(rows, sessions, show));
    list.dataset.count = rows.length;
    if (pick) await show(pick);
  };
  const button = h("button", { type: "button", id: "validate-button" }, "Validate");
  const keepFrame = h("input", { type: "checkbox", id: "validate-keep-frame" });
  const sensorMoved = h("input", { type: "checkbox", id: "validate-sensor-moved" });
  const setupBox = h("span", { id: "validate-setup" });
  button.addEventListener("click", async () => {
    status.textContent = "";
    button.disabled = true;
    try {
      const v = await postJSON(`/jobs/${job.id}/validate`, { session_id: Number(select.value),
        keep_frame: keepFrame.checked, sensor_moved: sensorMoved.checked });
      await refresh(v.id);
    } catch (err) { status.textContent = err.message; } finally { button.disabled = false; }
  });
  (async () => {
    try {
      const [me, all] = await Promise.all([api(`/sessions/${job.session_id}`), api("/sessions?limit=1000")]);
      sessions = all.data;
      const same = sessions.filter((s) => s.robot_key === me.robot_key && s.measurement === me.measurement);
      setupBox.replaceChildren(me.measurement === "position"
        ? h("label", { class: "check", title: "By default the tracker frame is registered on the session (6 DoF), as after a new set-up." },
          keepFrame, "keep the stored tracker frame")
        : h("label", { class: "check", title: "Register the cable's anchor and zero offset on the session." },
          sensorMoved, "the sensor moved"));
      select.replaceChildren(...same.map((s) => h("option", { value: s.id, selected: s.id === job.session_id ? null : true },
        `${s.id}: ${s.name} (${s.n_samples} points)${s.id === job.session_id ? " — this run's session" : ""}`)));
      await refresh(null);
    } catch (err) { list.replaceChildren(stateBox(err.message, "error-state")); }
  })();
  return h("section", { class: "card", "aria-labelledby": "val-h", id: "validation-card" },
    h("h2", { id: "val-h" }, "Validation on another session"),
    h("p", { class: "small muted" }, "Scores this run's calibrated model on a newly measured session of the same robot: the same metrics, per point, beside the nominal robot. ",
      "For tracker data the tracker frame is registered on the session first (the robot untouched); for cable data the anchor, when the sensor moved."),
    h("div", { class: "toolbar" }, h("label", { for: "validate-session", class: "small" }, "Session"), select, setupBox, button),
    status, list, figures);
}
