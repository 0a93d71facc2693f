// A screenshot of a kata episode in Lichtblick (the open-source continuation
// of Foxglove Studio, which reads the same layouts), as in README's
// "In Foxglove": load the episode from a URL, import kata's layout through
// the app's own "View > Import layout from file…", play to a moment, pause,
// and take the picture. Headless Chromium through playwright-core.
//
//   node tools/foxglove-screenshot.js APP_URL EPISODE_URL LAYOUT.json OUT.png [SECONDS]
//
// APP_URL: a Lichtblick web build being served (its `web/.webpack`, from
// `yarn web:build:dev`); EPISODE_URL: the episode's MCAP over HTTP with
// range requests (the same server will do); SECONDS: how far to play
// [default 9]. Needs `npm install playwright-core` and Chromium at
// /usr/bin/chromium (Debian's `chromium`).
const { chromium } = require("playwright-core");
const fs = require("fs");

async function main() {
  const [app, episode, layoutPath, out, seconds = "9"] = process.argv.slice(2);
  if (!out) {
    throw new Error("usage: foxglove-screenshot.js APP_URL EPISODE_URL LAYOUT.json OUT.png [SECONDS]");
  }
  const layout = fs.readFileSync(layoutPath, "utf8");
  const browser = await chromium.launch({
    executablePath: "/usr/bin/chromium",
    args: ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
      "--disable-background-networking", "--disable-component-update", "--disable-sync"],
  });
  const page = await browser.newPage({ viewport: { width: 1600, height: 900 } });
  // The app asks for the layout file through the File System Access API;
  // answer with kata's layout as a person picking it would.
  await page.addInitScript((text) => {
    window.showOpenFilePicker = async () => [
      { getFile: async () => new File([text], "kata-layout.json", { type: "application/json" }) },
    ];
  }, layout);
  await page.goto(`${app}/?ds=remote-file&ds.url=${encodeURIComponent(episode)}`);
  await page.waitForTimeout(6000);
  await page.click('[data-testid="AppMenuButton"]');
  await page.getByText("View", { exact: true }).hover();
  await page.getByText("Import layout from file…").click();
  await page.waitForTimeout(2000);
  await page.keyboard.press("Escape");
  await page.keyboard.press("["); // the left sidebar closed, for room
  // Let the plots load the whole episode, then play to the moment.
  await page.waitForTimeout(30000);
  await page.click('[data-testid="play-button"]');
  await page.waitForTimeout(parseFloat(seconds) * 1000);
  await page.click('[data-testid="play-button"]');
  await page.waitForTimeout(3000);
  await page.mouse.move(10, 10);
  await page.screenshot({ path: out });
  await browser.close();
}

main().catch((e) => {
  console.error(e);
  process.exit(1);
});
