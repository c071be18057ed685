// Opens npd-rt logs in a viewer in headless Chromium, with npd-rt's layout,
// and checks what the viewer shows against `npd info --json` of the same log
// and the log's own messages (read with @mcap/core's streaming reader and
// decoded by the log's own ros2msg schemas from CDR with @foxglove/rosmsg and
// @foxglove/rosmsg2-serialization, as Foxglove decodes them). The
// viewer is Foxglove Studio 1.48 (the app bundle of the npm package
// @foxglove/studio-base, mounted by index.html), or with --app DIR a web
// build of Lichtblick (scripts/lichtblick-check.sh makes one):
//
//   opens      the data source sidebar shows the log (start, end, duration)
//   start      the timeline starts at the log's first message (not 1970)
//   duration   its length is the log's, and the recorded steps at the run's
//              rate (so playback at 1x takes as long as the run simulated)
//   topics     every topic with its schema and message count
//   problems   the Problems tab (Lichtblick: Alerts) lists none (a schema
//              the viewer rejects shows there); Lichtblick's two advisories
//              for any 1 kHz log ("High frequency topics detected",
//              "Transform topics detected") are reported, not failed
//   3D         the 3D panel changes from the start of the log to its end
//              (the arm, drawn from the URDF on /robot_description and
//              posed by the log, moved); in Studio, the panel at the end
//              also differs with /robot_description hidden (the URDF is
//              drawn). The panel is saved as NAME-3d-start.png,
//              NAME-3d-end.png and NAME-3d-no-urdf.png
//   plots      every series of every Plot panel (as the panel exports it)
//              is the log's messages: same log times, same values
//   log        the Log panel, played to the end, has every /rosout line
//              with its level (rcl_interfaces/msg/Log's 10/20/30/40/50 as
//              the panel's DEBUG/INFO/WARN/ERROR/FATAL), source and text;
//              in Studio, the rows in view print lines of /rosout
//
// Usage: node check.mjs --npd NPD --shots DIR [--app DIR] [--jobs N] --layout LAYOUT.json
//            [--self-test LOG] LOG... [--layout LAYOUT.json LOG...]...
//        node check.mjs --npd NPD --layout LAYOUT.json --shots DIR --app DIR --live CONFIG [--live-rate HZ] OUT
// Each LOG (and the --self-test LOG) is viewed with the --layout before it.
// --jobs N views N logs at a time, each in a page of its own (default 3:
// on the 2-core VM, 3 logs took 40 s together against 65 s one by one);
// the results are printed in the order given, with report.json in DIR.
// --live runs `npd run CONFIG --live` into OUT and watches it in Lichtblick
// (Open connection, Foxglove WebSocket) while it runs: every topic listed,
// the 3D arm moving, every Plot panel filling; after the run, every plotted
// value is one of the log's, in the log's order (a live viewer stamps
// messages with its own clock, so values, not times, are compared).
// --self-test writes broken copies of LOG (variants.mjs: a schema missing a
// nested type, a schema with an unknown type, a message at time 0,
// wall-clock time squeezed 50x, an arm that never moves, a torn tail),
// checks that each fails a check it breaks, and that LOG itself passes
// (LOG is then checked like the others).
// Exit status: 0 all passed, 1 a check failed, 2 bad usage.
import { execFileSync } from "node:child_process";
import { mkdirSync, readFileSync, writeFileSync } from "node:fs";
import { basename, dirname, join, resolve } from "node:path";
import { chromium } from "playwright-core";
import { serve } from "./server.mjs";
import { decoderOf, readLog, writeVariant, VARIANTS } from "./variants.mjs";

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
    "usage: node check.mjs --npd NPD --shots DIR [--app DIR] [--jobs N] --layout LAYOUT.json [--self-test LOG] LOG...",
  );
  process.exit(2);
}

function parseArgs(argv) {
  const opts = { logs: [], selfTest: null, jobs: 3 };
  const logAt = (path) => {
    if (!opts.layout) usage(`no --layout before ${path}`);
    return { log: resolve(path), layout: resolve(opts.layout) };
  };
  for (let i = 0; i < argv.length; i++) {
    const a = argv[i];
    if (a === "--npd") opts.npd = argv[++i];
    else if (a === "--layout") opts.layout = argv[++i];
    else if (a === "--shots") opts.shots = argv[++i];
    else if (a === "--self-test") opts.selfTest = logAt(argv[++i]);
    else if (a === "--jobs") opts.jobs = Number(argv[++i]);
    else if (a === "--app") opts.app = resolve(argv[++i]);
    else if (a === "--live") opts.live = resolve(argv[++i]);
    else if (a === "--live-rate") opts.liveRate = argv[++i];
    else if (a.startsWith("--")) usage(`unknown option ${a}`);
    else if (opts.live) opts.logs.push({ log: resolve(a) });
    else opts.logs.push(logAt(a));
  }
  if (!opts.npd || !opts.layout || !opts.shots) usage("--npd, --layout and --shots are required");
  if (!(Number.isInteger(opts.jobs) && opts.jobs > 0)) usage("--jobs takes a whole number above 0");
  if (opts.live) {
    if (!opts.app) usage("--live needs --app (Lichtblick's web build)");
    if (opts.logs.length !== 1) usage("--live takes one output directory");
    return opts;
  }
  const self = opts.selfTest;
  if (self && !opts.logs.some((l) => l.log === self.log)) opts.logs.unshift(self);
  if (opts.logs.length === 0) usage("no log given");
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

/// Lichtblick's alerts that any 1 kHz log with transforms raises: advice
/// about performance, not a fault of the log.
const ADVISORIES = [/^High frequency topics detected/, /^Transform topics detected/];

/// A log's data source times, as the sidebar (Studio) or the tooltip of the
/// playback bar's info button (Lichtblick) shows them.
function sourceTimes(text) {
  const after = (label) => {
    const i = text.indexOf(label);
    return i < 0 ? "" : text.slice(i + label.length, i + label.length + 60);
  };
  return {
    startMs: parseStudioTime(after("START TIME")),
    endMs: parseStudioTime(after("END TIME")),
    durationS: parseDuration(after("DURATION")),
  };
}

/// Topic rows: Studio "/topic\nschema\ncount", Lichtblick
/// "/topic\nschema\n1000.00 Hz\ncount"; live, Lichtblick lists
/// "/topic\nschema" and maybe a rate. Schemas are ROS 2 type names
/// (npd_msgs/msg/Step).
function topicRows(text, live = false) {
  const topics = {};
  const re = live
    ? /^(\/[\w/]+)\n(\w+\/msg\/\w+)$/gm
    : /^(\/[\w/]+)\n([\w./]+)\n(?:[\d.,]+ Hz\n)?([\d,]+)$/gm;
  for (const m of text.matchAll(re)) {
    topics[m[1]] = { schema: m[2], count: m[3] === undefined ? undefined : Number(m[3].replaceAll(",", "")) };
  }
  return topics;
}

/// Lichtblick's info button: the leftmost button of the playback bar.
async function hoverSourceInfo(page) {
  const at = await page.evaluate(() => {
    const bottom = Math.max(...[...document.querySelectorAll("button")].map((b) => b.getBoundingClientRect().bottom));
    const bar = [...document.querySelectorAll("button")]
      .map((b) => b.getBoundingClientRect())
      .filter((r) => r.width > 0 && bottom - r.bottom < 40);
    bar.sort((p, q) => p.x - q.x);
    return bar.length ? { x: bar[0].x + bar[0].width / 2, y: bar[0].y + bar[0].height / 2 } : undefined;
  });
  if (!at) return "";
  await page.mouse.move(at.x, at.y);
  const tip = page.locator("[role=tooltip]").filter({ hasText: "DURATION" });
  await tip.waitFor({ timeout: 5000 }).catch(() => {});
  const text = (await tip.allInnerTexts()).join("\n");
  await page.mouse.move(800, 5);
  return text;
}

/// What each viewer needs: how to open a log, where it shows the source,
/// the topics and the problems, and how its panels export what they show.
const VIEWERS = {
  studio: {
    name: "Foxglove Studio 1.48",
    url: (port, file) => `/?layoutId=npd-rt&ds=remote-file&ds.url=${encodeURIComponent(file)}`,
    async source(page, topics) {
      await page.waitForSelector("text=DURATION", { timeout: 120_000 });
      // The duration appears before the topic list is complete: wait until
      // it holds as many topics as the log (or 30 s).
      for (let i = 0; i < 60; i++) {
        if (Object.keys(topicRows(await page.innerText("body"))).length >= topics) break;
        await page.waitForTimeout(500);
      }
      const text = await page.locator("text=CURRENT SOURCE").locator("xpath=../../../../..").innerText();
      return { sidebar: text, ...sourceTimes(text), topics: topicRows(await page.innerText("body")) };
    },
    async problems(page) {
      await page.getByRole("tab", { name: /Problems/ }).click();
      await page.waitForTimeout(500);
      // The sidebar's text: the source, its times, the tabs, then the list.
      const side = await page.locator("text=CURRENT SOURCE").locator("xpath=../../../../..").innerText();
      const list = side.slice(side.lastIndexOf("Problems") + "Problems".length);
      const problems = list
        .split("\n")
        .map((l) => l.trim())
        .filter((l) => l && !/^\d+$/.test(l) && !/^no problems found$/i.test(l));
      return { problems, advisories: [] };
    },
    /// The Log panel's records as "Copy log to clipboard" gives them (its
    /// list only renders the rows in view): the message events it holds,
    /// as read from the log, with their schema. The level is the one the
    /// panel shows: Studio maps rcl_interfaces/msg/Log's levels (and ROS
    /// 1's) to its own (panels/Log/conversion.js) and prints their names
    /// (LevelToString.js); foxglove.Log's levels are its own.
    async logRecords(page) {
      await page.getByTitle("Copy log to clipboard").click();
      const records = JSON.parse(await page.evaluate(() => navigator.clipboard.readText()));
      return records.map((r) => ({
        level: (/^(rcl_interfaces\/msg|rosgraph_msgs)\/Log$/.test(r.schemaName) ? ROS_LEVELS : LEVELS)[r.message.level] ?? "?????",
        name: r.message.name,
        message: r.message.msg ?? r.message.message,
      }));
    },
    /// The rows the Log panel renders (those in view), as it prints them:
    /// "[ INFO][time][name]: message".
    async renderedLogRows(page) {
      const panel = page.locator(".mosaic-window").filter({ has: page.getByTitle("Copy log to clipboard") }).first();
      const text = await panel.innerText();
      return [...text.matchAll(/^\[\s*(\w+)\]\[[^\]]*\]\[([^\]]*)\]:\s*(.*)$/gm)].map((m) => ({
        level: m[1],
        name: m[2],
        message: m[3].trim(),
      }));
    },
    /// Plot panel → its "Download plot data as CSV" button.
    async plotDownloads(page, w) {
      const button = w.getByTitle("Download plot data as CSV");
      return (await button.count()) === 0 ? undefined : () => button.click();
    },
    /// The 3D panel with and without what /robot_description draws: the
    /// panel's settings (its gear) list the topic with a visibility toggle;
    /// screenshots of the panel with it on and off, then it is on again.
    async withAndWithoutUrdf(page) {
      const arm = threeD(page);
      await arm.hover();
      await arm.locator("button").filter({ has: page.locator("[data-testid=SettingsIcon]") }).first().click();
      const label = page.getByText("/robot_description", { exact: true });
      await label.waitFor({ timeout: 10_000 });
      // The row's toggle shows when the row is hovered.
      const toggle = page
        .locator("div")
        .filter({ has: label })
        .filter({ has: page.getByTitle("Toggle visibility") })
        .last()
        .getByTitle("Toggle visibility");
      const flip = async () => {
        await label.hover();
        await toggle.click();
        await page.mouse.move(800, 5);
        await page.waitForTimeout(1000);
      };
      await page.mouse.move(800, 5);
      await page.waitForTimeout(500);
      const shown = await arm.screenshot();
      await flip();
      const hidden = await arm.screenshot();
      await flip();
      return { shown, hidden };
    },
  },
  lichtblick: {
    name: "Lichtblick",
    url: (port, file) =>
      `/?ds=remote-file&ds.url=${encodeURIComponent(file)}&layoutUrl=${encodeURIComponent(`http://127.0.0.1:${port}/layout.json`)}`,
    async source(page, topics) {
      await page.getByRole("tab", { name: /Topics/ }).waitFor({ timeout: 120_000 });
      await page.getByRole("tab", { name: /Topics/ }).click();
      let rows = {};
      for (let i = 0; i < 120; i++) {
        rows = topicRows(await page.innerText("body"));
        if (Object.keys(rows).length >= topics) break;
        await page.waitForTimeout(500);
      }
      if (Object.keys(rows).length === 0) throw new Error("no topics listed");
      const text = await hoverSourceInfo(page);
      return { sidebar: text, ...sourceTimes(text), topics: rows };
    },
    async problems(page) {
      await page.getByRole("tab", { name: /Alerts/ }).click();
      await page.waitForTimeout(500);
      // The Alerts list: each alert's title, then its text.
      const body = await page.innerText("body");
      const start = body.indexOf("Layouts\n");
      const end = body.indexOf("\n3D\n", start);
      const lines = body
        .slice(start + "Layouts\n".length, end < 0 ? undefined : end)
        .split("\n")
        .map((l) => l.trim())
        .filter((l) => l && !/^no alerts found$/i.test(l));
      // Titles are followed by their explanation; keep the titles of the
      // known advisories apart.
      const advisories = lines.filter((l) => ADVISORIES.some((re) => re.test(l)));
      const rest = [];
      for (let i = 0; i < lines.length; i++) {
        if (ADVISORIES.some((re) => re.test(lines[i]))) {
          i++; // its explanation
          continue;
        }
        rest.push(lines[i]);
      }
      return { problems: rest, advisories };
    },
    /// "Copy Logs": "[LEVEL] [time] [name] message" per line (the level as
    /// the panel shows it). Seeking back
    /// to the log's first instant and playing shows the records of that
    /// instant twice (once from the seek, once played); a line equal to the
    /// one before it, stamp and all, is counted once.
    async logRecords(page) {
      await page.getByTitle("Copy Logs").first().click();
      const text = await page.evaluate(() => navigator.clipboard.readText());
      const lines = text.split("\n").filter((l) => l);
      return lines
        .filter((l, i) => i === 0 || l !== lines[i - 1])
        .map((l) => {
          const m = /^\[(\w+)\] \[[^\]]*\] \[([^\]]*)\] (.*)$/.exec(l);
          return m ? { level: m[1] === "WARNING" ? "WARN" : m[1], name: m[2], message: m[3] } : { level: "?", message: l };
        });
    },
    /// Plot panel → its context menu's "Download plot data as CSV".
    async plotDownloads(page, w) {
      return async () => {
        // Right-click the plot area, away from its legend (top left); the
        // menu may take a second try while the panel redraws.
        const box = await w.boundingBox();
        const item = page
          .getByText("Download plot data as CSV", { exact: true })
          .filter({ visible: true })
          .first();
        // No menu of an earlier panel may still be open.
        for (let i = 0; i < 5 && (await item.isVisible()); i++) {
          await page.keyboard.press("Escape");
          await page.waitForTimeout(300);
        }
        for (const [fx, fy] of [[0.75, 0.7], [0.6, 0.8], [0.9, 0.6]]) {
          await page.mouse.click(box.x + box.width * fx, box.y + box.height * fy, { button: "right" });
          if (await item.waitFor({ timeout: 2000 }).then(() => true, () => false)) break;
        }
        await item.click();
        await item.waitFor({ state: "hidden", timeout: 2000 }).catch(() => page.keyboard.press("Escape"));
      };
    },
  },
};

/// Titles of the layout's Plot panels.
function plotTitlesOf(layout) {
  return new Set(
    Object.entries(layout.configById)
      .filter(([id]) => id.startsWith("Plot!"))
      .map(([, c]) => c.title),
  );
}

/// What each Plot panel of the layout draws, as the panel itself exports it:
/// title -> label (Studio) or path (Lichtblick) -> [[stamp ns, value]].
async function readPlots(page, viewer, titles) {
  const plots = {};
  const windows = page.locator(".mosaic-window");
  for (let i = 0; i < (await windows.count()); i++) {
    const w = windows.nth(i);
    const title = (await w.innerText()).split("\n")[0].trim();
    if (!titles.has(title)) continue;
    const download = await viewer.plotDownloads(page, w);
    if (!download) continue;
    const [file] = await Promise.all([page.waitForEvent("download"), download()]);
    // Lichtblick names the file after the panel it exported.
    if (viewer === VIEWERS.lichtblick && file.suggestedFilename() !== `${title}.csv`) {
      throw new Error(`the CSV of panel "${title}" came as ${file.suggestedFilename()}`);
    }
    plots[title] = Object.fromEntries(parseCsv(readFileSync(await file.path(), "utf8")));
  }
  return plots;
}

/// Opens one log in the viewer and reads what it shows.
async function view(browser, opts, { log, layout: layoutFile }, info, shot) {
  const viewer = VIEWERS[opts.app ? "lichtblick" : "studio"];
  const layout = JSON.parse(readFileSync(layoutFile, "utf8"));
  const plotTitles = plotTitlesOf(layout);
  const server = await serve({
    root: opts.app ?? dirname(new URL(import.meta.url).pathname),
    layout: layoutFile,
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
  const seen = { errors, viewer: viewer.name };
  try {
    await page.goto(`http://127.0.0.1:${port}${viewer.url(port, file)}`);
    try {
      Object.assign(seen, await viewer.source(page, Object.keys(info.topics ?? {}).length));
      seen.opened = true;
    } catch {
      seen.opened = false;
    }
    Object.assign(seen, await viewer.problems(page));
    if (seen.opened) {
      // Back to the start (a viewer opens a log 99 ms in, and a panel then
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
          // Playing shows "Pause"; at the end of the log the viewer stops,
          // and "Play" is back. (A log of a few ms may end before "Pause"
          // shows.)
          await page
            .getByTitle("Pause", { exact: true })
            .waitFor({ timeout: 5000 })
            .catch(() => {});
          await page.getByTitle("Play", { exact: true }).waitFor({ timeout: 300_000 });
          await page.waitForTimeout(1000);
          // The arm moved in the 3D panel between the start and the end.
          const after = await arm.screenshot();
          writeFileSync(shot.replace(/\.png$/, "-3d-start.png"), before);
          writeFileSync(shot.replace(/\.png$/, "-3d-end.png"), after);
          seen.armMoved = await changed(page, before, after);
          seen.logRecords = await viewer.logRecords(page);
          if (viewer.renderedLogRows) seen.logRendered = await viewer.renderedLogRows(page);
          // What the URDF draws at the end: the panel with /robot_description
          // shown against hidden (measured in Studio).
          if (viewer.withAndWithoutUrdf) {
            try {
              const { shown, hidden } = await viewer.withAndWithoutUrdf(page);
              writeFileSync(shot.replace(/\.png$/, "-3d-no-urdf.png"), hidden);
              seen.urdfDrawn = await changed(page, shown, hidden);
            } catch (err) {
              seen.urdfError = String(err.message ?? err).split("\n")[0];
            }
          }
        } catch (err) {
          seen.playError = String(err.message ?? err).split("\n")[0];
        }
      } else {
        seen.playError = `not played: a timeline of ${seen.durationS} s`;
      }
      // What each Plot panel draws, as the panel itself exports it.
      seen.plots = await readPlots(page, viewer, plotTitles);
    }
    await page.screenshot({ path: shot });
  } finally {
    await context.close();
    server.close();
  }
  return seen;
}

/// What the viewer should show, computed from the log's own messages
/// (decoded by its schemas): the series of every Plot panel of the layout
/// (title -> label -> [[log time ns, value]]), the /rosout lines and the
/// largest wake-up lateness [s].
function expectedView(layout, log) {
  const byTopic = new Map();
  for (const c of log.channels.values()) byTopic.set(c.topic, c.id);
  const decode = decoderOf(log);
  const decoded = new Map();
  const messagesOf = (topic) => {
    if (!decoded.has(topic)) {
      if (!byTopic.has(topic)) throw new Error(`no topic ${topic}`);
      const id = byTopic.get(topic);
      decoded.set(
        topic,
        log.messages.filter((m) => m.channelId === id).map((m) => [m.logTime, decode(m)]),
      );
    }
    return decoded.get(topic);
  };
  // A plotted number: float64 as it is, (u)int64 (BigInt) as the viewer
  // plots it, a Number; anything else (an empty array's [0]) is no point.
  const number = (v) => (typeof v === "bigint" ? Number(v) : typeof v === "number" ? v : undefined);
  const plots = {};
  const paths = {};
  for (const [id, config] of Object.entries(layout.configById)) {
    if (!id.startsWith("Plot!")) continue;
    plots[config.title] = {};
    paths[config.title] = {};
    for (const path of config.paths) {
      // Paths of npd-rt's layout are "/topic.field" or "/topic.field[i]".
      const m = /^(\/[\w/]+)\.(\w+)(?:\[(\d+)\])?$/.exec(path.value);
      if (!m) throw new Error(`layout path ${path.value} is not /topic.field[i]`);
      const [, topic, field, index] = m;
      paths[config.title][path.label] = path.value;
      plots[config.title][path.label] = messagesOf(topic)
        .map(([t, msg]) => [t, number(index === undefined ? msg[field] : msg[field]?.[Number(index)])])
        .filter(([, v]) => v !== undefined);
    }
  }
  const lateness = messagesOf("/npd/step").map(([, m]) => Number(m.wake_late_ns ?? 0));
  return {
    plots,
    paths,
    logRecords: messagesOf("/rosout").map(([, m]) => ({
      level: RCL_LEVELS[m.level] ?? `level ${m.level}`,
      name: m.name,
      message: m.msg,
    })),
    maxLateS: lateness.reduce((a, b) => Math.max(a, b), 0) / 1e9,
  };
}

/// Every plotted point is a message of the log at its log time with its
/// value, and every message of the log is plotted.
/// (Studio names a series by its label, Lichtblick by its path.)
function plotsMatch(seen, expected, paths) {
  const wrong = [];
  let points = 0;
  for (const [title, series] of Object.entries(expected)) {
    const shown = seen?.[title];
    if (!shown) {
      wrong.push(`${title}: no panel`);
      continue;
    }
    for (const [label, want] of Object.entries(series)) {
      const got = shown[label] ?? shown[paths?.[title]?.[label]] ?? [];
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

/// The problems check: none, besides the known advisories (named).
function problemsCheck(seen) {
  const problems = seen.problems ?? ["not read"];
  const advisories = seen.advisories ?? [];
  return [
    "problems",
    problems.length === 0,
    (problems.join(" | ") || "none") +
      (advisories.length ? ` (advisories, not failed: ${advisories.join("; ")})` : ""),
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
  add("opens", seen.opened, seen.opened ? `${seen.viewer} shows the source`: `${seen.viewer} shows no source or topics after 60 s`);
  if (!seen.opened) {
    add(...problemsCheck(seen));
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
  add(...problemsCheck(seen));
  // The arm is drawn from the URDF (Studio: the panel differs with
  // /robot_description hidden), and it moved (the panel differs between
  // the start and the end of the log).
  const drawn =
    seen.urdfDrawn !== undefined
      ? `; the URDF draws ${(100 * seen.urdfDrawn).toFixed(2)} % of it at the end`
      : seen.urdfError
        ? `; what the URDF draws not measured: ${seen.urdfError}`
        : "";
  add(
    "3D",
    (seen.armMoved ?? 0) >= 0.002 && (seen.urdfDrawn === undefined ? !seen.urdfError : seen.urdfDrawn >= 0.002),
    seen.armMoved === undefined
      ? seen.playError ?? "not played"
      : `${(100 * seen.armMoved).toFixed(2)} % of the 3D panel's pixels changed from the start to the end${drawn}`,
  );
  add("plots", ...plotsMatch(seen.plots, expected.plots, expected.paths));
  const line = (r) => `${r.level} [${r.name}] ${r.message}`;
  const shown = (seen.logRecords ?? []).map(line);
  const want = expected.logRecords.map(line);
  const firstDiff = want.findIndex((w, i) => shown[i] !== w);
  // Studio: the rows in view, as the panel prints them, are lines of the
  // log (the level's name printed from the rcl level).
  const rendered = seen.logRendered?.map(line);
  const strange = rendered?.find((r) => !want.includes(r));
  add(
    "log",
    !seen.playError &&
      shown.length === want.length &&
      firstDiff < 0 &&
      (rendered === undefined || (rendered.length > 0 && strange === undefined)),
    seen.playError
      ? seen.playError
      : shown.length !== want.length
      ? `Log panel ${shown.length} records, /rosout ${want.length}`
      : firstDiff >= 0
        ? `record ${firstDiff}: panel "${shown[firstDiff]}", log "${want[firstDiff]}"`
        : rendered !== undefined && rendered.length === 0
          ? "the Log panel renders no row"
          : strange !== undefined
            ? `the Log panel renders "${strange}", not a line of /rosout`
            : `${want.length} records with their levels (${[...new Set(expected.logRecords.map((r) => r.level))].join(", ")}), sources and text${rendered ? `; the ${rendered.length} rows in view print the same` : ""}`,
  );
  return checks;
}

/// The level names a Log panel shows (Studio's LevelToString, Lichtblick's).
/// foxglove.Log's levels are these.
const LEVELS = { 1: "DEBUG", 2: "INFO", 3: "WARN", 4: "ERROR", 5: "FATAL" };
/// rcl_interfaces/msg/Log's levels (DEBUG=10 ... FATAL=50), as the log
/// writes them: what the panel must show for each.
const RCL_LEVELS = { 10: "DEBUG", 20: "INFO", 30: "WARN", 40: "ERROR", 50: "FATAL" };
/// How Studio 1.48 maps a ROS log level (ROS 1's 1/2/4/8/16, ROS 2's
/// 10/20/30/40/50) to its own (panels/Log/conversion.js, rosLevelToLogLevel).
const ROS_LEVELS = { 1: "DEBUG", 10: "DEBUG", 2: "INFO", 20: "INFO", 4: "WARN", 30: "WARN", 8: "ERROR", 40: "ERROR", 16: "FATAL", 50: "FATAL" };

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

/// A free TCP port on the loopback.
async function freePort() {
  const { createServer } = await import("node:net");
  return new Promise((res) => {
    const s = createServer().listen(0, "127.0.0.1", () => {
      const { port } = s.address();
      s.close(() => res(port));
    });
  });
}

/// The first plotted point (of [[viewer stamp, value]]) that is not the
/// log's next value ([[log time, value]]), or -1: every plotted value must
/// come later in the log than the one before. The viewer stamps live
/// messages with its clock in ms, and messages that arrive in the same ms
/// may be plotted in any order among themselves: such a group must come
/// later in the log as a whole.
function notInLogOrder(got, values) {
  const same = (a, b) => Math.abs(a - b) <= 1e-9 * Math.max(1, Math.abs(a));
  let j = 0;
  for (let i = 0; i < got.length; ) {
    let end = i;
    while (end < got.length && got[end][0] === got[i][0]) end++;
    const used = new Set();
    for (let g = i; g < end; g++) {
      let k = j;
      while (k < values.length && (used.has(k) || !same(values[k][1], got[g][1]))) k++;
      if (k === values.length) return g;
      used.add(k);
    }
    j = Math.max(...used) + 1;
    i = end;
  }
  return -1;
}

/// The live check: `npd run --live` watched in Lichtblick.
async function liveCheck(browser, opts, layout) {
  const { spawn } = await import("node:child_process");
  const { connect } = await import("node:net");
  const out = opts.logs[0].log;
  const port = await freePort();
  const addr = `127.0.0.1:${port}`;
  const duration = 30;
  const run = spawn(
    opts.npd,
    [
      ...["run", opts.live, "--live", addr, "--duration", String(duration), "--out", out, "--json"],
      ...(opts.liveRate ? ["--live-rate", opts.liveRate] : []),
    ],
    { stdio: ["ignore", "pipe", "pipe"] },
  );
  let runOut = "";
  let runErr = "";
  run.stdout.on("data", (d) => (runOut += d));
  run.stderr.on("data", (d) => (runErr += d));
  const ended = new Promise((res) => run.on("exit", (code) => res(code)));
  // Wait for the server.
  for (let i = 0; i < 200; i++) {
    const up = await new Promise((res) => {
      const c = connect(port, "127.0.0.1", () => (c.destroy(), res(true)));
      c.on("error", () => res(false));
    });
    if (up) break;
    await new Promise((r) => setTimeout(r, 100));
  }
  const server = await serve({ root: opts.app, layout: resolve(opts.layout), logs: out });
  const web = server.address().port;
  const context = await browser.newContext({ viewport: { width: 1600, height: 1000 }, timezoneId: "UTC" });
  const page = await context.newPage();
  const errors = [];
  page.on("pageerror", (e) => errors.push(String(e)));
  const seen = { viewer: "Lichtblick (live)", errors };
  const plotTitles = plotTitlesOf(layout);
  const t0 = Date.now();
  try {
    await page.goto(
      `http://127.0.0.1:${web}/?ds=foxglove-websocket&ds.url=${encodeURIComponent(`ws://${addr}`)}&layoutUrl=${encodeURIComponent(`http://127.0.0.1:${web}/layout.json`)}`,
    );
    await page.getByRole("tab", { name: /Topics/ }).click({ timeout: 60_000 });
    // Until the listed topics stop changing (the server advertises them all
    // at once; their number is the log format's, checked against the log below).
    let listedBefore = -1;
    for (let i = 0; i < 60; i++) {
      seen.topicsText = await page.innerText("body");
      seen.topics = topicRows(seen.topicsText, true);
      const listed = Object.keys(seen.topics).length;
      if (listed > 0 && listed === listedBefore) break;
      listedBefore = listed;
      await page.waitForTimeout(500);
    }
    seen.connectedAfterS = (Date.now() - t0) / 1000;
    await page.waitForTimeout(2000);
    const arm = threeD(page);
    const before = await arm.screenshot();
    await page.waitForTimeout(3000);
    seen.armMoved = await changed(page, before, await arm.screenshot());
    await page.screenshot({ path: join(opts.shots, "live.png") });
    Object.assign(seen, await VIEWERS.lichtblick.problems(page));
    seen.plots = await readPlots(page, VIEWERS.lichtblick, plotTitles);
    seen.readAfterS = (Date.now() - t0) / 1000;
  } catch (err) {
    seen.error = String(err.message ?? err).split("\n")[0];
  } finally {
    await context.close();
    server.close();
  }
  const code = await ended;
  const checks = [];
  const add = (name, ok, detail) => checks.push([name, Boolean(ok), detail]);
  add(
    "run",
    code === 0 || code === 3,
    `npd run --live ended ${code}${code === 4 ? " (recording incomplete)" : ""}${seen.error ? `; ${seen.error}` : ""}`,
  );
  const log = join(out, "run.mcap");
  const info = npdInfo(opts.npd, log);
  const want = Object.keys(info.topics ?? {});
  const listed = Object.keys(seen.topics ?? {});
  add(
    "topics",
    want.length > 0 && want.every((t) => listed.includes(t)) && listed.length === want.length,
    `listed live: ${listed.join(", ") || "none"} (after ${seen.connectedAfterS} s)`,
  );
  add(...problemsCheck(seen));
  add(
    "3D",
    (seen.armMoved ?? 0) >= 0.002,
    seen.armMoved === undefined ? "not seen" : `${(100 * seen.armMoved).toFixed(2)} % of the 3D panel's pixels changed in 3 s`,
  );
  // Every plotted value is one of the log's, in order.
  let expected;
  try {
    expected = expectedView(layout, readLog(readFileSync(log)));
  } catch (err) {
    expected = { plots: {}, paths: {} };
    add("log", false, `unreadable: ${err.message ?? err}`);
  }
  const wrong = [];
  let points = 0;
  let repeated = 0;
  for (const [title, series] of Object.entries(expected.plots)) {
    for (const [label, values] of Object.entries(series)) {
      const all = seen.plots?.[title]?.[label] ?? seen.plots?.[title]?.[expected.paths[title][label]] ?? [];
      // Lichtblick's live CSV can hold the newest points twice (the end of
      // its kept data and its newest block overlap): a point equal to an
      // earlier one, stamp and value, is counted once.
      const keys = new Set();
      const got = all.filter(([t, v]) => {
        const key = `${t} ${v}`;
        return keys.has(key) ? false : keys.add(key);
      });
      repeated += all.length - got.length;
      if (got.length < 20) {
        wrong.push(`${title} / ${label}: ${got.length} points`);
        continue;
      }
      const bad = notInLogOrder(got, values);
      // The comparison can fail: against the log's values moved by a
      // millionth, it must.
      const moved = values.map(([t, v]) => [t, v + 1e-6 * Math.max(1, Math.abs(v))]);
      if (notInLogOrder(got, moved) < 0) wrong.push(`${title} / ${label}: matched moved values too`);
      if (bad >= 0) {
        const near = got.slice(Math.max(0, bad - 3), bad + 3).map(([, v]) => v);
        (seen.failedSeries ??= {})[`${title} / ${label}`] = { got, log: values.map(([t, v]) => [String(t), v]) };
        wrong.push(`${title} / ${label}: point ${bad} of ${got.length} (${got[bad][1]}) is not next in the log (plotted around it: ${near.join(", ")})`);
      }
      else points += got.length;
    }
  }
  add(
    "plots",
    wrong.length === 0 && points > 0,
    wrong.slice(0, 3).join("; ") || `${Object.keys(expected.plots).length} panels, ${points} live points, each the log's next value${repeated ? ` (${repeated} exported twice, counted once)` : ""}`,
  );
  const failed = print("live", checks, errors);
  writeFileSync(
    join(opts.shots, "live.json"),
    JSON.stringify({ checks, run: { code, stderr: runErr, summary: runOut }, seen: { ...seen, plots: undefined } }, (k, v) => (typeof v === "bigint" ? String(v) : v), 2),
  );
  return failed;
}

/// Runs the thunks at most `n` at a time; resolves to their results in order.
async function limited(thunks, n) {
  const results = new Array(thunks.length);
  let next = 0;
  const worker = async () => {
    while (next < thunks.length) {
      const i = next++;
      results[i] = await thunks[i]();
    }
  };
  await Promise.all(Array.from({ length: Math.min(n, thunks.length) }, worker));
  return results;
}

/// The logs to view: each given log, then the self-test's broken copies
/// (written into the shots directory), each with the variant it breaks.
async function tasksOf(opts) {
  const tasks = opts.logs.map((l) => ({ ...l, name: basename(dirname(l.log)) }));
  if (opts.selfTest) {
    for (const variant of VARIANTS) {
      const path = join(opts.shots, `broken-${variant.name}.mcap`);
      await writeVariant(opts.selfTest.log, path, variant);
      tasks.push({ log: path, layout: opts.selfTest.layout, name: `broken-${variant.name}`, variant });
    }
  }
  return tasks;
}

/// Views one log and judges what the viewer showed.
async function checkOne(browser, opts, task) {
  const info = npdInfo(opts.npd, task.log);
  const seen = await view(browser, opts, task, info, join(opts.shots, `${task.name}.png`));
  let expected;
  try {
    const layout = JSON.parse(readFileSync(task.layout, "utf8"));
    expected = expectedView(layout, readLog(readFileSync(task.log)));
  } catch (err) {
    expected = { plots: { [`unreadable log: ${err.message ?? err}`]: {} }, logRecords: [], maxLateS: 0 };
  }
  console.error(`viewer check: viewed ${task.name}`);
  return { checks: judge(seen, info, expected), seen };
}

/// Prints one result; returns whether it is as it must be (a log passes,
/// a broken copy fails a check its variant breaks).
function report1(task, { checks, seen }, report) {
  const { plots, ...rest } = seen;
  const points = Object.fromEntries(
    Object.entries(plots ?? {}).map(([t, series]) => [
      t,
      Object.fromEntries(Object.entries(series).map(([l, p]) => [l, p.length])),
    ]),
  );
  report.push({ name: task.name, log: task.log, checks, seen: { ...rest, plot_points: points } });
  const failed = print(task.name, checks, seen.errors);
  if (!task.variant) return failed === 0;
  const caught = checks.filter(([c, ok]) => !ok && task.variant.breaks.includes(c));
  const by = caught.length > 0 ? `caught by ${caught.map((c) => c[0]).join(", ")}` : "NOT CAUGHT";
  console.log(`  self-test: ${task.variant.what}: ${by}`);
  return caught.length > 0;
}

async function main() {
  const opts = parseArgs(process.argv.slice(2));
  mkdirSync(opts.shots, { recursive: true });
  const browser = await chromium.launch({ executablePath: "/usr/bin/chromium", args: CHROMIUM_ARGS });
  if (opts.live) {
    let status = 1;
    try {
      const layout = JSON.parse(readFileSync(opts.layout, "utf8"));
      status = (await liveCheck(browser, opts, layout)) > 0 ? 1 : 0;
    } finally {
      await browser.close();
    }
    process.exit(status);
  }
  const report = [];
  let status = 0;
  try {
    const tasks = await tasksOf(opts);
    const results = await limited(
      tasks.map((t) => () => checkOne(browser, opts, t)),
      opts.jobs,
    );
    tasks.forEach((t, i) => {
      if (!report1(t, results[i], report)) status = 1;
    });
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
