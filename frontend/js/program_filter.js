// The job page's "Filter a robot program" card: upload a RAPID, URScript or KRL program, get it back with
// its Cartesian targets rewritten through this job's calibrated model, and the summary of the corrections.
import { api, fmt, h, numCell } from "./common.js";

function summaryTable(targets) {
  return h("div", { class: "table-wrap" }, h("table", { id: "filter-table" },
    h("thead", {}, h("tr", {}, ["#", "line", "target", "dx [mm]", "dy [mm]", "dz [mm]", "|d| [mm]", "turn [deg]", "flags"]
      .map((t, i) => h("th", { scope: "col", class: i && i < 8 && i !== 2 ? "num" : null }, t)))),
    h("tbody", {}, targets.map((t) => h("tr", { dataset: { index: t.index, flagged: t.flags.length ? "true" : "false" } },
      numCell(t.index, 0), numCell(t.line, 0), h("td", {}, t.name || `(${t.kind})`),
      t.correction_mm.map((v) => numCell(v, 3)), numCell(t.correction_norm_mm, 3, { dataset: { metric: "correction" } }),
      numCell(t.correction_deg, 3), h("td", { class: "small" }, t.flags.length ? t.flags.join("; ") : "—"))))));
}

/** The program's text as the bytes it came in (UTF-8, or Latin-1 kept byte for byte). */
function programBlob(text, encoding) {
  if (encoding === "latin-1") return new Blob([Uint8Array.from(text, (c) => c.charCodeAt(0))], { type: "text/plain" });
  return new Blob([text], { type: "text/plain" });
}

export function programFilterCard(job) {
  const file = h("input", { type: "file", id: "program-file", accept: ".mod,.modx,.prg,.sys,.script,.urscript,.src,.dat,.txt" });
  const branch = h("select", { id: "program-branch" }, h("option", { value: "program" }, "as the configuration data says"),
    h("option", { value: "nearest" }, "nearest solution (configuration checks off)"));
  const tcp = h("input", { type: "text", id: "program-tcp", class: "wide", placeholder: "the model's tool point" });
  const threshold = h("input", { type: "number", id: "program-threshold", value: "2", min: "0.001", step: "any" });
  const button = h("button", { type: "submit", id: "filter-button" }, "Filter the program");
  const error = h("div", { class: "error", id: "filter-error", role: "alert" });
  const out = h("div", { id: "filter-result" });
  const form = h("form", { id: "filter-form", novalidate: true },
    h("div", { class: "row" },
      h("div", { class: "field" }, h("label", { for: "program-file" }, "Program"), file,
        h("span", { class: "hint" }, "RAPID (.mod .prg .sys), URScript (.script), KRL (.src .dat)")),
      h("div", { class: "field" }, h("label", { for: "program-branch" }, "IK branch"), branch),
      h("div", { class: "field" }, h("label", { for: "program-tcp" }, "Controller's tool X,Y,Z[,A,B,C]"), tcp),
      h("div", { class: "field" }, h("label", { for: "program-threshold" }, "Flag corrections over [mm]"), threshold),
      button), error);
  form.addEventListener("submit", async (e) => {
    e.preventDefault();
    error.textContent = "";
    if (!file.files[0]) { error.textContent = "Choose a program file."; return; }
    const fd = new FormData();
    fd.append("file", file.files[0]);
    fd.append("branch", branch.value);
    fd.append("threshold_mm", threshold.value || "2");
    if (tcp.value.trim()) fd.append("tcp", tcp.value.trim());
    button.disabled = true;
    out.dataset.ready = "false";
    try {
      const r = await api(`/jobs/${job.id}/filter`, { method: "POST", body: fd });
      const s = r.summary;
      out.replaceChildren(
        h("p", { id: "filter-summary" }, `${s.n_targets} targets (${s.language}), largest correction `,
          h("strong", { dataset: { value: s.max_correction_mm } }, `${fmt(s.max_correction_mm, 3)} mm`),
          ` / ${fmt(s.max_correction_deg, 3)} deg, ${s.n_flagged} flagged.`),
        h("div", { class: "toolbar" }, h("a", { class: "button", id: "filter-download", download: r.filename,
          href: URL.createObjectURL(programBlob(r.program, r.encoding)) }, `Download ${r.filename}`)),
        summaryTable(s.targets),
        s.notes.length ? h("ul", { class: "small", id: "filter-notes" }, s.notes.map((n) => h("li", {}, `line ${n.line}: ${n.note}`))) : null);
      out.dataset.ready = "true";
    } catch (err) {
      error.textContent = err.message;
      out.dataset.ready = "error";
    } finally { button.disabled = false; }
  });
  return h("section", { class: "card", "aria-labelledby": "filter-h", id: "filter-card" },
    h("h2", { id: "filter-h" }, "Filter a robot program"),
    h("p", { class: "small muted" }, "Rewrites each Cartesian target so that the controller, with its nominal kinematics, drives the calibrated tool onto the programmed pose (position and orientation); the configuration data and every other byte of the file stay as they are. ",
      h("a", { href: `/iso9283?job_id=${job.id}`, id: "iso-link" }, "ISO 9283 report with this model…")),
    form, out);
}
