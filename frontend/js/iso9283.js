// "/iso9283[?job_id=N]": plan the ISO 9283 test (cube, P1-P5, cycles, as a table or a robot program) and
// report a measured campaign: AP and RP per pose before and after compensation, figures, printable report.
import { api, postJSON, fmt, h, stateBox, renderPlot, plotCard, numCell } from "./common.js";

const app = document.getElementById("app");
const params = new URLSearchParams(location.search);
const jobParam = Number(params.get("job_id")) || null;
const KEYS = ["AP_p", "AP_x", "AP_y", "AP_z", "RP_l"];
const ORIENT = ["AP_a", "AP_b", "AP_c", "RP_a", "RP_b", "RP_c"];
const PARTS = [["before", "measured"], ["after_predicted", "after, predicted by the model"], ["after_measured", "after, measured"]];

function field(label, control, hint) {
  return h("div", { class: "field" }, h("label", { for: control.id }, label), control,
    hint ? h("span", { class: "hint" }, hint) : null);
}

function select(id, options, value) {
  return h("select", { id, name: id }, options.map(([v, t]) => h("option", { value: v, selected: v === value ? true : null }, t)));
}

function saveBlob(blob, name, id) {
  const a = h("a", { href: URL.createObjectURL(blob), download: name, id, class: "button secondary" }, `Download ${name}`);
  return a;
}

function numbers(text, n, what) {
  if (!text.trim()) return null;
  const v = text.split(",").map(Number);
  if (v.length < n[0] || v.length > n[1] || v.some((x) => !Number.isFinite(x))) throw new Error(`${what}: expected ${n[0]}${n[1] > n[0] ? ` to ${n[1]}` : ""} numbers separated by commas`);
  return v;
}

async function planCard() {
  const robots = (await api("/robots?limit=1000")).data;
  const robot = select("iso-robot", robots.map((r) => [r.key, `${r.key}: ${r.name}`]), "irb120");
  const tcp = h("input", { type: "text", id: "iso-tcp", value: "0,0,118", class: "wide" });
  const size = h("input", { type: "number", id: "iso-size", min: "1", step: "any", placeholder: "largest" });
  const plane = select("iso-plane", ["C1-C2-C7-C8", "C2-C3-C8-C5", "C3-C4-C5-C6", "C4-C1-C6-C7"].map((p) => [p, p]), "C1-C2-C7-C8");
  const cycles = h("input", { type: "number", id: "iso-cycles", value: "30", min: "2", max: "1000" });
  const approach = h("input", { type: "number", id: "iso-approach", value: "2", min: "0", max: "30", step: "any" });
  const button = h("button", { type: "submit", id: "plan-button" }, "Plan the test");
  const error = h("div", { class: "error", id: "plan-error", role: "alert" });
  const out = h("div", { id: "plan-result" });
  const body = () => {
    const b = { robot: robot.value, plane: plane.value, cycles: Number(cycles.value), approach: Number(approach.value) };
    const t = numbers(tcp.value, [3, 6], "tool");
    if (t) b.tcp = t;
    if (size.value) b.cube_size = Number(size.value);
    return b;
  };
  const form = h("form", { id: "plan-form", novalidate: true },
    h("div", { class: "row" }, field("Robot", robot), field("Test tool X,Y,Z[,A,B,C]", tcp, "in the flange frame, mm and deg"),
      field("Cube edge [mm]", size, "empty: the largest that fits"), field("Measuring plane", plane),
      field("Cycles", cycles), field("Approach [deg]", approach, "every joint arrives from below"), button), error);
  form.addEventListener("submit", async (e) => {
    e.preventDefault();
    error.textContent = "";
    button.disabled = true;
    out.dataset.ready = "false";
    try {
      const b = body();
      const plan = await postJSON("/iso9283/plan", { ...b, format: "json" });
      const programs = h("div", { class: "toolbar", id: "plan-downloads" },
        saveBlob(new Blob([plan.csv], { type: "text/csv" }), `iso9283-${plan.robot}.csv`, "plan-csv"));
      for (const [fmtKey, label] of [["rapid", "RAPID"], ["urscript", "URScript"], ["krl", "KRL"]]) {
        const btn = h("button", { type: "button", class: "secondary", id: `plan-${fmtKey}` }, `${label} program`);
        btn.addEventListener("click", async () => {
          btn.disabled = true;
          try {
            const text = await api("/iso9283/plan", { method: "POST", body: JSON.stringify({ ...b, format: fmtKey }),
              headers: { "Content-Type": "application/json", Accept: "text/plain" } });
            const ext = { rapid: "mod", urscript: "script", krl: "src" }[fmtKey];
            const link = saveBlob(new Blob([text], { type: "text/plain" }), `iso9283-${plan.robot}.${ext}`, `plan-${fmtKey}-download`);
            btn.replaceWith(link);
          } catch (err) { error.textContent = err.message; btn.disabled = false; }
        });
        programs.append(btn);
      }
      out.replaceChildren(
        h("p", { id: "plan-summary" }, `Cube of `, h("strong", { dataset: { value: plan.size_mm } }, `${fmt(plan.size_mm, 1)} mm`),
          ` (largest found ${fmt(plan.largest_mm, 1)} mm) around (${plan.centre_mm.map((v) => fmt(v, 1)).join(", ")}) mm, plane ${plan.plane}, `,
          `${plan.cycles} cycles of ${plan.cycle_order.join(", ")}; ${plan.checked_points} points checked inside the joint limits with the orientation held.`),
        h("div", { class: "table-wrap" }, h("table", { id: "plan-table" },
          h("thead", {}, h("tr", {}, ["pose", "x [mm]", "y [mm]", "z [mm]", ...[1, 2, 3, 4, 5, 6].map((j) => `q${j} [deg]`)]
            .map((t, i) => h("th", { scope: "col", class: i ? "num" : null }, t)))),
          h("tbody", {}, plan.points.map((p) => h("tr", {}, h("td", {}, p.pose), p.xyz_mm.map((v) => numCell(v, 2)),
            p.joints_deg.map((v) => numCell(v, 3))))))),
        programs);
      out.dataset.ready = "true";
    } catch (err) {
      error.textContent = err.message;
      out.dataset.ready = "error";
    } finally { button.disabled = false; }
  });
  return h("section", { class: "card", "aria-labelledby": "plan-h" }, h("h2", { id: "plan-h" }, "Plan the test"),
    h("p", { class: "small muted" }, "The largest cube inside the reachable workspace with the tool orientation held (ISO 9283 clause 6), P1 at its centre and P2–P5 on the measuring plane's diagonals at 10 % from the corners, each cycle P1, P5, P4, P3, P2. Add the attained x, y, z (and a, b, c) columns to the plan table to make the measurement file."),
    form, out);
}

function poseTable(report) {
  const keys = report.orientation ? [...KEYS, ...ORIENT] : KEYS;
  const rows = [];
  for (const [part, label] of PARTS) {
    if (!report[part]) continue;
    for (const s of report[part].poses) {
      rows.push(h("tr", { dataset: { part, pose: s.pose } }, h("th", { scope: "row" }, `P${s.pose}`), h("td", {}, label),
        numCell(s.n, 0), keys.map((k) => numCell(s[k], 4, { dataset: { metric: k, value: s[k] } }))));
    }
  }
  return h("div", { class: "table-wrap" }, h("table", { id: "iso-table" },
    h("caption", { class: "small muted", style: "text-align:left" }, "AP (clause 7.2.1) and RP (clause 7.2.2) per pose; mm and deg, robot base frame."),
    h("thead", {}, h("tr", {}, h("th", { scope: "col" }, "pose"), h("th", { scope: "col" }, "campaign"), h("th", { scope: "col", class: "num" }, "n"),
      keys.map((k) => h("th", { scope: "col", class: "num" }, k)))),
    h("tbody", {}, rows)));
}

function reportCard() {
  const meas = h("input", { type: "file", id: "iso-measurements", accept: ".csv,text/csv" });
  const after = h("input", { type: "file", id: "iso-after", accept: ".csv,text/csv" });
  const job = h("input", { type: "number", id: "iso-job", min: "1", value: jobParam || "", placeholder: "none" });
  const button = h("button", { type: "submit", id: "report-button" }, "Compute the report");
  const error = h("div", { class: "error", id: "report-error", role: "alert" });
  const out = h("div", { id: "report-result" });
  const formData = (format) => {
    const fd = new FormData();
    fd.append("measurements", meas.files[0]);
    if (after.files[0]) fd.append("after", after.files[0]);
    if (job.value) fd.append("job_id", job.value);
    fd.append("format", format);
    return fd;
  };
  const form = h("form", { id: "report-form", novalidate: true },
    h("div", { class: "row" }, field("Measurement file (CSV)", meas, "pose, cycle, x_c, y_c, z_c, x, y, z [, a_c..c, a, b, c] [, q1..q6]"),
      field("After compensation (optional)", after, "the same campaign run with compensated commands"),
      field("Model of job (optional)", job, "predicts AP with its compensated commands (needs q1..q6)"), button), error);
  form.addEventListener("submit", async (e) => {
    e.preventDefault();
    error.textContent = "";
    if (!meas.files[0]) { error.textContent = "Choose a measurement file."; return; }
    button.disabled = true;
    out.dataset.ready = "false";
    try {
      const r = await api("/iso9283/report", { method: "POST", body: formData("json") });
      const rep = r.report;
      const summary = PARTS.filter(([p]) => rep[p]).map(([p, label]) =>
        h("li", { dataset: { part: p } }, `${label}: largest AP_p `, h("strong", { dataset: { value: rep[p].summary.AP_p } }, `${fmt(rep[p].summary.AP_p, 4)} mm`),
          `, largest RP_l ${fmt(rep[p].summary.RP_l, 4)} mm`));
      const download = h("button", { type: "button", id: "report-html" }, "Printable report (HTML)");
      download.addEventListener("click", async () => {
        download.disabled = true;
        try {
          const html = await api("/iso9283/report", { method: "POST", body: formData("html"), headers: { Accept: "text/html" } });
          download.replaceWith(saveBlob(new Blob([html], { type: "text/html" }), "iso9283-report.html", "report-download"));
        } catch (err) { error.textContent = err.message; download.disabled = false; }
      });
      out.replaceChildren(
        h("section", { class: "card", "aria-labelledby": "sum-h" }, h("h2", { id: "sum-h" }, "Result"),
          h("p", { class: "small muted" }, `${rep.standard}: ${rep.n_poses} poses, ${rep.n_cycles} cycles${rep.model ? ` · model of job ${rep.model.job_id} (${rep.model.algorithm})` : ""}.`),
          h("ul", { id: "iso-summary" }, summary), h("div", { class: "toolbar" }, download), poseTable(rep)),
        plotCard("plot-iso-bars", "AP_p and RP_l per pose, before and after"),
        plotCard("plot-iso-clouds", "Attained positions around the commanded pose (x-y above, x-z below)", { tall: true }));
      out.dataset.ready = "true";
      await Promise.all([renderPlot(document.getElementById("plot-iso-bars"), null, { figure: Promise.resolve(r.figures.bars) }),
        renderPlot(document.getElementById("plot-iso-clouds"), null, { figure: Promise.resolve(r.figures.clouds) })]);
      out.dataset.plotsDone = "true";
    } catch (err) {
      error.textContent = err.message;
      out.dataset.ready = "error";
    } finally { button.disabled = false; }
  });
  return h("section", { class: "card", "aria-labelledby": "rep-h" }, h("h2", { id: "rep-h" }, "Report a measured campaign"),
    h("p", { class: "small muted" }, "Pose accuracy AP (the barycentre of the attained positions against the commanded one) and pose repeatability RP_l = mean(l) + 3 S_l per pose, before and after compensation."),
    form, out);
}

async function main() {
  let plan;
  try { plan = await planCard(); } catch (err) {
    app.replaceChildren(h("h1", {}, "ISO 9283"), stateBox(err.message, "error-state"));
    app.dataset.ready = "error";
    return;
  }
  app.replaceChildren(
    h("p", { class: "crumbs" }, h("a", { href: "/" }, "Sessions"), " / ISO 9283", jobParam ? [" / ", h("a", { href: `/jobs/${jobParam}` }, `job ${jobParam}`)] : null),
    h("h1", {}, "ISO 9283 pose accuracy and repeatability"), plan, reportCard());
  app.dataset.ready = "true";
}

main();
