// Opens npd-rt logs in Foxglove Studio 1.48 (the app bundle of the npm
// package @foxglove/studio-base) in headless Chromium, with npd-rt's layout,
// and checks what the viewer shows against `npd info --json` of the same log
// and the log's own messages (read with @mcap/core's streaming reader):
//
//   opens      the data source sidebar shows the log (start, end, duration)
//   start      the timeline starts at the log's first message (not 1970)
//   duration   its length is the log's, and the recorded steps at the run's
//              rate (so playback at 1x takes as long as the run simulated)
//   topics     every topic with its schema and message count
//   problems   the Problems tab lists none (a schema the viewer rejects
//              shows there)
//   3D         the 3D panel changes from the start of the log to its end
//              (the arm moved)
//   plots      every series of every Plot panel (as the panel exports it)
//              is the log's messages: same log times, same values
//   log        the Log panel, played to the end, has every /log record
//              with its level and text
//
// Usage: node check.mjs --npd NPD --layout LAYOUT.json --shots DIR LOG...
//        node check.mjs --npd NPD --layout LAYOUT.json --shots DIR --self-test LOG
// --self-test writes broken copies of LOG (variants.mjs: a type list in a
// schema, a message at time 0, wall-clock time squeezed 50x, an arm that
// never moves, a torn tail), checks that each fails a check it breaks, and
// that LOG itself passes.
// Exit status: 0 all passed, 1 a check failed, 2 bad usage.
import { execFileSync } from "node:child_process";
import { mkdirSync, readFileSync, writeFileSync } from "node:fs";
import { basename, dirname, join, resolve } from "node:path";
import { chromium } from "playwright-core";
import { serve } from "./server.mjs";
import { readLog, writeVariant, VARIANTS } from "./variants.mjs";

const CHROMIUM_ARGS = [
  "--no-sandbox",
  "--disable-gpu",
  "--disable-quic",
  "--no-first-run",
  "--disable-background-networking",
  "--disable-component-update",
  "--disable-sync",
];

function usage(msg) {
  console.error(`viewer check: ${msg}`);
  console.error(
    "usage: node check.mjs --npd NPD --layout LAYOUT.json --shots DIR [--self-test] LOG...",
  );
  process.exit(2);
}

function parseArgs(argv) {
  const opts = { logs: [], selfTest: false };
  for (let i = 0; i < argv.length; i++) {
    const a = argv[i];
    if (a === "--npd") opts.npd = argv[++i];
    else if (a === "--layout") opts.layout = argv[++i];
    else if (a === "--shots") opts.shots = argv[++i];
    else if (a === "--self-test") opts.selfTest = true;
    else if (a.startsWith("--")) usage(`unknown option ${a}`);
    else opts.logs.push(resolve(a));
  }
  if (!opts.npd || !opts.layout || !opts.shots) usage("--npd, --layout and --shots are required");
  if (opts.logs.length === 0) usage("no log given");
  if (opts.selfTest && opts.logs.length !== 1) usage("--self-test takes one log");
  return opts;
}

/// What npd itself reads from the log (the mcap crate, an independent reader).
function npdInfo(npd, log) {
  try {
    const out = execFileSync(npd, ["info", "--json", log], {
      encoding: "utf8",
      stdio: ["ignore", "pipe", "pipe"],
    });
    return JSON.parse(out);
  } catch (err) {
    return { error: String(err.stderr ?? err).trim() };
  }
}

/// "2026-12-13 11:50:05.762 AM GMT" (Studio's format, timezone UTC) -> ms.
function parseStudioTime(text) {
  const m = /(\d{4})-(\d{2})-(\d{2})\s+(\d{1,2}):(\d{2}):(\d{2})\.(\d{3})\s*(AM|PM)/.exec(text);
  if (!m) return undefined;
  let hour = Number(m[4]) % 12;
  if (m[8] === "PM") hour += 12;
  return Date.UTC(+m[1], +m[2] - 1, +m[3], hour, +m[5], +m[6], +m[7]);
}

function iso(ms) {
  return Number.isFinite(ms) ? new Date(ms).toISOString() : "unreadable";
}

/// "0:00:02.003" -> s.
function parseDuration(text) {
  const m = /(\d+):(\d{2}):(\d{2}(?:\.\d+)?)/.exec(text);
  return m ? Number(m[1]) * 3600 + Number(m[2]) * 60 + Number(m[3]) : undefined;
}

/// Rows of a Plot panel's "Download plot data as CSV": label -> [[receive ns, value]].
function parseCsv(text) {
  const series = new Map();
  for (const line of text.split("\n").slice(1)) {
    const [, receive, , label, value] = line.split(",");
    if (label === undefined) continue;
    const [sec, nsec = "0"] = receive.split(".");
    const ns = BigInt(sec) * 1_000_000_000n + BigInt(nsec.padEnd(9, "0"));
    if (!series.has(label)) series.set(label, []);
    series.get(label).push([ns, Number(value)]);
  }
  return series;
}

/// The 3D panel of npd-rt's layout.
function threeD(page) {
  return page
    .locator(".mosaic-window")
    .filter({ has: page.getByText("3D", { exact: true }) })
    .first();
}

/// Fraction of pixels that differ (by more than 48 in a channel) between
/// two screenshots of the same element.
async function changed(page, a, b) {
  return page.evaluate(
    async ([a64, b64]) => {
      const pixels = async (b64) => {
        const bytes = Uint8Array.from(atob(b64), (c) => c.charCodeAt(0));
        const bitmap = await createImageBitmap(new Blob([bytes], { type: "image/png" }));
        const canvas = new OffscreenCanvas(bitmap.width, bitmap.height);
        const ctx = canvas.getContext("2d");
        ctx.drawImage(bitmap, 0, 0);
        return ctx.getImageData(0, 0, bitmap.width, bitmap.height).data;
      };
      const [pa, pb] = [await pixels(a64), await pixels(b64)];
      if (pa.length !== pb.length) return 1;
      let n = 0;
      for (let i = 0; i < pa.length; i += 4) {
        if (Math.max(...[0, 1, 2].map((k) => Math.abs(pa[i + k] - pb[i + k]))) > 48) n++;
      }
      return n / (pa.length / 4);
    },
    [a.toString("base64"), b.toString("base64")],
  );
}

/// Opens one log in Studio and reads what it shows.
async function view(browser, opts, log, info, shot) {
  const server = await serve({
    root: dirname(new URL(import.meta.url).pathname),
    layout: resolve(opts.layout),
    logs: dirname(log),
  });
  const port = server.address().port;
  const context = await browser.newContext({
    viewport: { width: 1600, height: 1000 },
    timezoneId: "UTC",
    permissions: ["clipboard-read", "clipboard-write"],
  });
  const page = await context.newPage();
  const errors = [];
  page.on("pageerror", (e) => errors.push(String(e)));
  page.on("console", (m) => {
    if (m.type() === "error" && !m.text().startsWith("Failed to load resource")) errors.push(m.text());
  });
  page.on("response", (r) => {
    if (r.status() >= 400) errors.push(`HTTP ${r.status()} for ${r.url()}`);
  });
  const file = `http://127.0.0.1:${port}/logs/${encodeURIComponent(basename(log))}`;
  const seen = { errors };
  try {
    await page.goto(
      `http://127.0.0.1:${port}/?layoutId=npd-rt&ds=remote-file&ds.url=${encodeURIComponent(file)}`,
    );
    try {
      await page.waitForSelector("text=DURATION", { timeout: 120_000 });
      // The duration appears before the topic list is complete: wait until
      // it holds as many topics as the log (or 30 s).
      const topics = Object.keys(info.topics ?? {}).length;
      for (let i = 0; i < 60; i++) {
        const body = await page.innerText("body");
        if ([...body.matchAll(/^\/[\w/]+\n[\w.]+\n[\d,]+\n/gm)].length >= topics) break;
        await page.waitForTimeout(500);
      }
    } catch {
      seen.opened = false;
    }
    if (seen.opened !== false) {
      const text = await page.locator("text=CURRENT SOURCE").locator("xpath=../../../../..").innerText();
      const after = (label) => {
        const i = text.indexOf(label);
        return i < 0 ? "" : text.slice(i + label.length, i + label.length + 60);
      };
      seen.opened = true;
      seen.sidebar = text;
      seen.startMs = parseStudioTime(after("START TIME"));
      seen.endMs = parseStudioTime(after("END TIME"));
      seen.durationS = parseDuration(after("DURATION"));
      seen.topics = {};
      const body = await page.innerText("body");
      const re = /^(\/[\w/]+)\n([\w.]+)\n([\d,]+)\n/gm;
      for (const m of body.matchAll(re)) {
        seen.topics[m[1]] = { schema: m[2], count: Number(m[3].replaceAll(",", "")) };
      }
    }
    await page.getByRole("tab", { name: /Problems/ }).click();
    await page.waitForTimeout(500);
    // The sidebar's text: the source, its times, the tabs, then the list.
    const side = await page.locator("text=CURRENT SOURCE").locator("xpath=../../../../..").innerText();
    const list = side.slice(side.lastIndexOf("Problems") + "Problems".length);
    seen.problems = list
      .split("\n")
      .map((l) => l.trim())
      .filter((l) => l && !/^\d+$/.test(l) && !/^no problems found$/i.test(l));
    if (seen.opened) {
      // Back to the start (Studio opens a log 99 ms in, and a panel then
      // shows only the newest record before that), then play the log to its
      // end at 1x, as a user would: the Log panel then holds every record.
      // A timeline longer than 2 minutes is not played (it is wrong anyway).
      if ((seen.durationS ?? Infinity) <= 120) {
        try {
          for (let i = 0; i < 5; i++) {
            await page.getByTitle("Seek backward").click();
            await page.waitForTimeout(200);
          }
          await page.waitForTimeout(1000);
          const arm = threeD(page);
          const before = await arm.screenshot();
          await page.getByTitle("Play", { exact: true }).click();
          // Playing shows "Pause"; at the end of the log Studio stops, and
          // "Play" is back. (A log of a few ms may end before "Pause" shows.)
          await page
            .getByTitle("Pause", { exact: true })
            .waitFor({ timeout: 5000 })
            .catch(() => {});
          await page.getByTitle("Play", { exact: true }).waitFor({ timeout: 300_000 });
          await page.waitForTimeout(1000);
          // The arm moved in the 3D panel between the start and the end.
          seen.armMoved = await changed(page, before, await arm.screenshot());
          // The Log panel's records, as its "Copy log to clipboard" gives
          // them (its list only renders the rows in view).
          await page.getByTitle("Copy log to clipboard").click();
          seen.logRecords = JSON.parse(await page.evaluate(() => navigator.clipboard.readText()));
        } catch (err) {
          seen.playError = String(err.message ?? err).split("\n")[0];
        }
      } else {
        seen.playError = `not played: a timeline of ${seen.durationS} s`;
      }
      // What each Plot panel draws, as the panel itself exports it.
      seen.plots = {};
      const windows = page.locator(".mosaic-window");
      for (let i = 0; i < (await windows.count()); i++) {
        const w = windows.nth(i);
        const button = w.getByTitle("Download plot data as CSV");
        if ((await button.count()) === 0) continue;
        const title = (await w.innerText()).split("\n")[0].trim();
        const [download] = await Promise.all([page.waitForEvent("download"), button.click()]);
        const csv = await download.path().then((p) => readFileSync(p, "utf8"));
        seen.plots[title] = Object.fromEntries(parseCsv(csv));
      }
    }
    await page.screenshot({ path: shot });
  } finally {
    await context.close();
    server.close();
  }
  return seen;
}

/// What the viewer should show, computed from the log's own messages: the
/// series of every Plot panel of the layout (title -> label -> [[log time ns,
/// value]]), the /log records and the largest wake-up lateness [s].
function expectedView(layout, log) {
  const byTopic = new Map();
  for (const c of log.channels.values()) byTopic.set(c.topic, c.id);
  const decoded = new Map();
  const messagesOf = (topic) => {
    if (!decoded.has(topic)) {
      const id = byTopic.get(topic);
      decoded.set(
        topic,
        log.messages
          .filter((m) => m.channelId === id)
          .map((m) => [m.logTime, JSON.parse(new TextDecoder().decode(m.data))]),
      );
    }
    return decoded.get(topic);
  };
  const plots = {};
  for (const [id, config] of Object.entries(layout.configById)) {
    if (!id.startsWith("Plot!")) continue;
    plots[config.title] = {};
    for (const path of config.paths) {
      // Paths of npd-rt's layout are "/topic.field" or "/topic.field[i]".
      const m = /^(\/[\w/]+)\.(\w+)(?:\[(\d+)\])?$/.exec(path.value);
      if (!m) throw new Error(`layout path ${path.value} is not /topic.field[i]`);
      const [, topic, field, index] = m;
      plots[config.title][path.label] = messagesOf(topic)
        .map(([t, msg]) => [t, index === undefined ? msg[field] : msg[field]?.[Number(index)]])
        .filter(([, v]) => typeof v === "number");
    }
  }
  const lateness = messagesOf("/timing").map(([, m]) => m.wake_late_ns ?? 0);
  return {
    plots,
    logRecords: messagesOf("/log").map(([, m]) => m),
    maxLateS: lateness.reduce((a, b) => Math.max(a, b), 0) / 1e9,
  };
}

/// Every plotted point is a message of the log at its log time with its
/// value, and every message of the log is plotted.
function plotsMatch(seen, expected) {
  const wrong = [];
  let points = 0;
  for (const [title, series] of Object.entries(expected)) {
    const shown = seen?.[title];
    if (!shown) {
      wrong.push(`${title}: no panel`);
      continue;
    }
    for (const [label, want] of Object.entries(series)) {
      const got = shown[label] ?? [];
      if (got.length !== want.length) {
        wrong.push(`${title} / ${label}: ${got.length} points, log ${want.length}`);
        continue;
      }
      const bad = got.findIndex(
        ([t, v], i) => t !== want[i][0] || Math.abs(v - want[i][1]) > 1e-9 * Math.max(1, Math.abs(want[i][1])),
      );
      if (bad >= 0) {
        wrong.push(`${title} / ${label}: point ${bad} is (${got[bad]}), log (${want[bad]})`);
        continue;
      }
      points += got.length;
    }
  }
  return [
    wrong.length === 0 && points > 0,
    wrong.slice(0, 3).join("; ") || `${Object.keys(expected).length} panels, ${points} points equal to the log's`,
  ];
}

/// Every check on one log: a list of [name, ok, detail].
function judge(seen, info, expected) {
  const checks = [];
  const add = (name, ok, detail) => checks.push([name, Boolean(ok), detail]);
  if (info.error) {
    add("npd info", false, info.error);
    return checks;
  }
  add("opens", seen.opened, seen.opened ? "shown in the data source sidebar" : "no DURATION after 60 s");
  if (!seen.opened) {
    add("problems", seen.problems.length === 0, seen.problems.join(" | ") || "none");
    return checks;
  }
  const startMs = Number(BigInt(info.start_ns) / 1_000_000n);
  add(
    "start",
    seen.startMs !== undefined && Math.abs(seen.startMs - startMs) <= 1,
    `viewer ${iso(seen.startMs)}, first message ${iso(startMs)}`,
  );
  // Lockstep logs carry simulated time; realtime logs wall-clock time, which
  // a late last step stretches by its lateness.
  const rate = Number(info.metadata.rate_hz);
  const simulated = info.steps_recorded / rate;
  // A realtime run takes at least its schedule; late steps and the stop
  // record after the last step may add up to the largest lateness + 0.1 s.
  const early = 5 / rate + 0.0015;
  const late = early + (info.metadata.mode === "lockstep" ? 0 : expected.maxLateS + 0.1);
  add(
    "duration",
    seen.durationS !== undefined &&
      Math.abs(seen.durationS - info.duration_s) <= 0.0015 &&
      seen.durationS >= simulated - early &&
      seen.durationS <= simulated + late,
    `viewer ${seen.durationS} s, log ${info.duration_s.toFixed(4)} s, ${info.steps_recorded} steps at ${rate} Hz = ${simulated} s (allowed -${early.toFixed(4)}/+${late.toFixed(4)} s)`,
  );
  const wrong = [];
  for (const [topic, t] of Object.entries(info.topics)) {
    const v = seen.topics[topic];
    if (!v || v.count !== t.count) wrong.push(`${topic}: viewer ${v ? v.count : "absent"}, log ${t.count}`);
  }
  for (const topic of Object.keys(seen.topics)) {
    if (!(topic in info.topics)) wrong.push(`${topic}: only in the viewer`);
  }
  add(
    "topics",
    wrong.length === 0,
    wrong.join("; ") || `${Object.keys(info.topics).length} topics, counts equal`,
  );
  add("problems", seen.problems.length === 0, seen.problems.join(" | ") || "none");
  add(
    "3D",
    (seen.armMoved ?? 0) >= 0.002,
    seen.armMoved === undefined
      ? seen.playError ?? "not played"
      : `${(100 * seen.armMoved).toFixed(2)} % of the 3D panel's pixels changed from the start to the end`,
  );
  add("plots", ...plotsMatch(seen.plots, expected.plots));
  const shown = (seen.logRecords ?? []).map((r) => `${r.message.level} ${r.message.message}`);
  const want = expected.logRecords.map((r) => `${r.level} ${r.message}`);
  const firstDiff = want.findIndex((w, i) => shown[i] !== w);
  add(
    "log",
    !seen.playError && shown.length === want.length && firstDiff < 0,
    seen.playError
      ? seen.playError
      : shown.length !== want.length
      ? `Log panel ${shown.length} records, /log ${want.length}`
      : firstDiff >= 0
        ? `record ${firstDiff}: panel "${shown[firstDiff]}", log "${want[firstDiff]}"`
        : `${want.length} records with their levels (${[...new Set(expected.logRecords.map((r) => LEVELS[r.level] ?? r.level))].join(", ")})`,
  );
  return checks;
}

/// foxglove.Log levels.
const LEVELS = { 1: "DEBUG", 2: "INFO", 3: "WARNING", 4: "ERROR", 5: "FATAL" };

function print(name, checks, errors) {
  const failed = checks.filter(([, ok]) => !ok).length;
  console.log(`${failed === 0 ? "PASS" : "FAIL"} ${name}`);
  for (const [check, ok, detail] of checks) {
    console.log(`  ${ok ? "ok  " : "FAIL"} ${check.padEnd(9)} ${detail}`);
  }
  if (errors.length > 0) {
    console.log(`  (console errors: ${errors.length}; first: ${errors[0].slice(0, 160)})`);
  }
  return failed;
}

async function main() {
  const opts = parseArgs(process.argv.slice(2));
  mkdirSync(opts.shots, { recursive: true });
  const layout = JSON.parse(readFileSync(opts.layout, "utf8"));
  const browser = await chromium.launch({ executablePath: "/usr/bin/chromium", args: CHROMIUM_ARGS });
  const report = [];
  let status = 0;
  try {
    const one = async (name, log) => {
      const info = npdInfo(opts.npd, log);
      const seen = await view(browser, opts, log, info, join(opts.shots, `${name}.png`));
      let expected;
      try {
        expected = expectedView(layout, readLog(readFileSync(log)));
      } catch (err) {
        expected = { plots: { [`unreadable log: ${err.message ?? err}`]: {} }, logRecords: [], maxLateS: 0 };
      }
      const checks = judge(seen, info, expected);
      const { plots, ...rest } = seen;
      const points = Object.fromEntries(
        Object.entries(plots ?? {}).map(([t, series]) => [
          t,
          Object.fromEntries(Object.entries(series).map(([l, p]) => [l, p.length])),
        ]),
      );
      report.push({ name, log, checks, seen: { ...rest, plot_points: points } });
      return { checks, failed: print(name, checks, seen.errors) };
    };
    if (opts.selfTest) {
      const good = await one("original", opts.logs[0]);
      if (good.failed > 0) status = 1;
      for (const variant of VARIANTS) {
        const path = join(opts.shots, `broken-${variant.name}.mcap`);
        await writeVariant(opts.logs[0], path, variant);
        const r = await one(`broken-${variant.name}`, path);
        const caught = r.checks.filter(([c, ok]) => !ok && variant.breaks.includes(c));
        console.log(
          `  self-test: ${variant.what}: ${caught.length > 0 ? `caught by ${caught.map((c) => c[0]).join(", ")}` : "NOT CAUGHT"}`,
        );
        if (caught.length === 0) status = 1;
      }
    } else {
      for (const log of opts.logs) {
        const name = basename(dirname(log));
        if ((await one(name, log)).failed > 0) status = 1;
      }
    }
  } finally {
    await browser.close();
    writeFileSync(join(opts.shots, "report.json"), JSON.stringify(report, null, 2));
  }
  process.exit(status);
}

main().catch((err) => {
  console.error(`viewer check: ${err.message ?? err}`);
  process.exit(1);
});
