// "/compare?job_ids=1,2,3": choose runs, Table II with the best per column, overlaid plots.
import { api, fmt, fmtDate, h, badge, stateBox, algorithms, methodLabel, renderPlot, plotCard, numCell } from "./common.js";
import { targetsVerdicts } from "./targets.js";

const app = document.getElementById("app");
const COLUMNS = [["train", "rmse", "RMSE"], ["train", "std", "Std (mean abs)"], ["train", "max", "Max"],
  ["test", "rmse", "RMSE"], ["test", "std", "Std (mean abs)"], ["test", "max", "Max"]];

function chosenFromUrl() {
  const raw = new URLSearchParams(location.search).get("job_ids") || "";
  return [...new Set(raw.split(",").map((s) => Number(s.trim())).filter((n) => Number.isInteger(n) && n > 0))];
}

function setUrl(ids) {
  const url = ids.length ? `/compare?job_ids=${ids.join(",")}` : "/compare";
  history.replaceState(null, "", url);
  const share = document.getElementById("share-link");
  if (share) { share.href = url; share.textContent = location.origin + url; }
}

function picker(jobs, sessions, chosen, algos, onChange) {
  if (!jobs.length) return stateBox("No finished runs yet. Start one on a session's page.");
  const sessionName = Object.fromEntries(sessions.map((s) => [s.id, s.name]));
  const filter = h("select", { id: "session-filter" }, h("option", { value: "" }, "all sessions"),
    sessions.filter((s) => jobs.some((j) => j.session_id === s.id)).map((s) => h("option", { value: s.id }, `${s.id}: ${s.name}`)));
  const body = h("tbody");
  const draw = () => {
    const sid = Number(filter.value) || null;
    body.replaceChildren(...jobs.filter((j) => !sid || j.session_id === sid).map((j) => h("tr", {},
      h("td", {}, h("input", { type: "checkbox", id: `pick-${j.id}`, value: j.id, checked: chosen.has(j.id),
        "aria-label": `job ${j.id} ${j.algorithm}` })),
      h("td", { class: "num" }, h("label", { for: `pick-${j.id}` }, j.id)),
      h("td", {}, methodLabel(j.algorithm, algos)),
      h("td", {}, sessionName[j.session_id] || j.session_id),
      h("td", { class: "small" }, `seed ${j.seed}`, Object.keys(j.options || {}).length ? ` · ${JSON.stringify(j.options)}` : ""),
      h("td", { class: "small" }, fmtDate(j.finished_at)))));
  };
  filter.addEventListener("change", draw);
  body.addEventListener("change", (e) => {
    if (e.target.type !== "checkbox") return;
    const id = Number(e.target.value);
    if (e.target.checked) chosen.add(id); else chosen.delete(id);
    onChange();
  });
  draw();
  const selectShown = (on) => {
    for (const box of body.querySelectorAll("input[type=checkbox]")) { box.checked = on; const id = Number(box.value); if (on) chosen.add(id); else chosen.delete(id); }
    onChange();
  };
  return h("div", {},
    h("div", { class: "toolbar" },
      h("label", { for: "session-filter", class: "small" }, "Session"), filter,
      h("button", { type: "button", class: "secondary", onclick: () => selectShown(true) }, "Choose all shown"),
      h("button", { type: "button", class: "secondary", onclick: () => selectShown(false) }, "Clear shown")),
    h("div", { class: "picker" }, h("table", { id: "picker" },
      h("thead", {}, h("tr", {}, ["", "job", "method", "session", "settings", "finished"].map((t) => h("th", { scope: "col" }, t)))), body)));
}

// a phone-width window shows the train RMSE and the three test columns beside the run (the
// train Std and Max are on a wider screen); the rest of the table scrolls under the run column
const NARROW = 640;

function table(rows, algos, note = null) {
  const columns = window.innerWidth <= NARROW
    ? COLUMNS.filter(([split, key]) => split === "test" || key === "rmse") : COLUMNS;
  const span = (split) => columns.filter(([s]) => s === split).length;
  // rows on different sessions (or test points) are not comparable: no stars, the note says why
  const best = columns.map(([split, key]) => {
    if (note) return null;
    const vals = rows.map((r) => r[split]?.[key]).filter((v) => v !== null && v !== undefined);
    return vals.length ? Math.min(...vals) : null;
  });
  const fitBest = Math.min(...rows.map((r) => r.fit_seconds ?? Infinity));
  // the explanation above the scrolling table (a caption would be as wide as the table)
  return h("div", {}, note ? h("p", { class: "notice", id: "compare-note", role: "note" }, note) : null,
    h("p", { class: "small muted", id: "compare-caption" }, "After calibration, mm. ★ lowest value per column. " +
      "\"best\" only when the lowest test RMSE beats the runner-up beyond the 95 % bootstrap interval of their difference; " +
      "\"tied\" marks runs within that noise of the lowest."),
    h("div", { class: "table-wrap" }, h("table", { id: "compare-table", "aria-describedby": "compare-caption" },
    h("thead", {},
      h("tr", {}, h("th", { colspan: 2 }), h("th", { colspan: 2, class: "wide-only" }), h("th", { colspan: span("train"), class: "num", scope: "colgroup" }, "train"),
        h("th", { colspan: span("test"), class: "num", scope: "colgroup" }, "test"), h("th", { colspan: 2 })),
      h("tr", {}, ["job", "method", "session", "state"].map((t, i) => h("th", { scope: "col", class: i >= 2 ? "wide-only" : null }, t)),
        columns.map(([, , t]) => h("th", { class: "num", scope: "col" }, `${t} [mm]`)),
        h("th", { class: "num", scope: "col" }, "test RMSE, 95 % interval [mm]"), h("th", { class: "num", scope: "col" }, "fit [s]"))),
    h("tbody", {}, rows.map((r) => h("tr", { dataset: { jobId: r.job_id, best: r.best }, class: r.best ? "best-row" : null },
      h("td", { class: "num" }, h("a", { href: `/jobs/${r.job_id}` }, r.job_id)),
      h("td", {}, methodLabel(r.algorithm, algos), r.best ? h("span", { class: "badge succeeded", style: "margin-left:.4rem" }, "best") : null,
        r.tied ? h("span", { class: "badge", style: "margin-left:.4rem", dataset: { tied: "true" } }, "tied") : null),
      h("td", { class: "num wide-only", title: r.session_name || "" }, h("a", { href: `/sessions/${r.session_id}` }, r.session_id)),
      h("td", { class: "wide-only" }, badge(r.status)),
      columns.map(([split, key], i) => {
        const v = r[split]?.[key];
        return numCell(v, 3, { class: `num${v !== null && v !== undefined && v === best[i] && rows.length > 1 ? " best" : ""}`,
          dataset: { split, metric: key, value: v ?? "" } });
      }),
      h("td", { class: "num nowrap", dataset: { interval: r.test_rmse_low ?? "" } },
        r.test_rmse_low === null || r.test_rmse_low === undefined ? "—" : `${fmt(r.test_rmse_low, 3)} – ${fmt(r.test_rmse_high, 3)}`),
      numCell(r.fit_seconds, 3, { class: `num${r.fit_seconds === fitBest && rows.length > 1 ? " best" : ""}` })))))));
}

function verdictLine(data, algos) {
  const leader = data.rows.find((r) => r.job_id === data.leader_job_id);
  if (!leader || !data.verdict) return null;
  const others = data.rows.filter((r) => r.diff_to_leader);
  const runner = others.sort((a, b) => a.diff_to_leader.diff - b.diff_to_leader.diff)[0];
  const how = data.paired ? "paired over the same test points" : "runs on different test points, compared unpaired";
  const text = !runner ? `Job ${leader.job_id} is the only run with a test split.`
    : `Job ${leader.job_id} (${leader.algorithm}) has the lowest test RMSE; job ${runner.job_id} (${runner.algorithm}) is ` +
      `${fmt(runner.diff_to_leader.diff, 4)} mm higher, 95 % interval ${fmt(runner.diff_to_leader.low, 4)} to ` +
      `${fmt(runner.diff_to_leader.high, 4)} mm (${how}): ` +
      (data.verdict === "best" ? "best beyond noise." : "tied within noise.");
  return h("p", { id: "verdict", class: "small", dataset: { verdict: data.verdict } }, text);
}

let generation = 0;
async function showComparison(ids, algos) {
  const gen = ++generation;
  const box = document.getElementById("comparison");
  box.dataset.ready = "false";
  if (!ids.length) { box.replaceChildren(stateBox("Choose two or more runs above to compare them.")); box.dataset.ready = "empty"; return; }
  box.replaceChildren(stateBox("Loading the comparison…"));
  let data;
  try { data = await api(`/compare?job_ids=${ids.join(",")}`); } catch (err) {
    if (gen === generation) { box.replaceChildren(stateBox(err.message, "error-state")); box.dataset.ready = "error"; }
    return;
  }
  if (gen !== generation) return;
  const withResult = data.rows.filter((r) => r.train);
  const hasEm = data.rows.some((r) => r.algorithm === "em" && r.train);
  const plots = [["bars", "RMSE / Std (mean abs) / Max per run, after calibration (test)"], ["errors", "Error per point after calibration (test points ◇)", true], ["ecdf", "ECDF of |error| after calibration (test)"]];
  if (hasEm) plots.push(["rounds", "Ensemble RMSE after each member or round (paper Fig. 2), other runs as dashed lines; member weights and out-of-fold RMSE beside it"]);
  box.replaceChildren(
    h("section", { class: "card", "aria-labelledby": "t2-h" }, h("h2", { id: "t2-h" }, "Table II: accuracy after calibration"), table(data.rows, algos, data.note), verdictLine(data, algos),
      withResult.length < data.rows.length ? h("p", { class: "muted small" }, "Runs that have not succeeded have no numbers.") : null),
    targetsVerdicts(data) || "",
    ...(withResult.length ? plots.map(([kind, title, tall]) => plotCard(`plot-${kind}`, title, { tall, minWidth: kind === "bars" && window.innerWidth >= 700 ? 640 : null })) : []));
  box.dataset.ready = "true";
  if (withResult.length) {
    await Promise.all(plots.map(([kind]) => renderPlot(document.getElementById(`plot-${kind}`), `/compare/plots/${kind}?job_ids=${ids.join(",")}`)));
  }
  if (gen === generation) box.dataset.plotsDone = "true";
}

async function main() {
  document.title = "Compare · ArmCal";
  const chosen = new Set(chosenFromUrl());
  app.replaceChildren(h("h1", {}, "Compare runs"),
    h("section", { class: "card", "aria-labelledby": "pick-h" }, h("h2", { id: "pick-h" }, "Runs"),
      h("div", { id: "pick" }, stateBox("Loading runs…")),
      h("p", { class: "small muted" }, "Link to this comparison: ", h("a", { id: "share-link", href: location.pathname + location.search }, location.href))),
    h("div", { id: "comparison" }));
  let algos, jobs, sessions;
  try {
    [algos, jobs, sessions] = await Promise.all([algorithms(), api("/jobs?status=succeeded&limit=1000"), api("/sessions?limit=1000")]);
  } catch (err) {
    document.getElementById("pick").replaceChildren(stateBox(err.message, "error-state"));
    return;
  }
  const ordered = () => [...chosen];
  let timer = null;
  const changed = () => {
    setUrl(ordered());
    clearTimeout(timer);
    timer = setTimeout(() => showComparison(ordered(), algos), 250);
  };
  document.getElementById("pick").replaceChildren(picker(jobs.data, sessions.data, chosen, algos, changed));
  setUrl(ordered());
  app.dataset.ready = "true";
  await showComparison(ordered(), algos);
}

main();
