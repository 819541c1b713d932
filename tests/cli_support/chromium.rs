//! Open a page in headless Chromium, as a user's browser would: its DOM after scripts ran,
//! its console messages and uncaught errors, a screenshot.
//!
//! Include with `mod cli_support;` (as `cli_support::chromium`) or on its own with
//! `#[path = "cli_support/chromium.rs"] mod chromium;`. Tests skip, loudly, where no Chromium
//! is installed, unless `VLAMOTOR_REQUIRE_CHROMIUM` is set (CI installs it and sets it), so
//! a missing browser there fails instead of passing silently. `VLAMOTOR_CHROMIUM` names the
//! binary when it is not `chromium` or `chromium-browser` on the PATH.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// How long one Chromium run may take before the test fails.
const TIMEOUT: Duration = Duration::from_secs(120);

/// A Chromium binary to drive.
#[derive(Debug, Clone)]
pub struct Chromium {
    /// The executable.
    pub binary: PathBuf,
}

/// What one headless run gave back.
#[derive(Debug, Clone)]
pub struct Run {
    /// Its stdout (the DOM, for `--dump-dom`).
    pub stdout: String,
    /// Its whole stderr (Chromium's log).
    pub stderr: String,
    /// The page's console messages and uncaught errors, one per line of the log.
    pub console: Vec<String>,
}

impl Chromium {
    /// The browser, or `None` after saying loudly that `test` is skipped. Panics instead when
    /// `VLAMOTOR_REQUIRE_CHROMIUM` is set.
    pub fn require(test: &str) -> Option<Chromium> {
        match Chromium::find() {
            Some(c) => Some(c),
            None => {
                assert!(
                    std::env::var_os("VLAMOTOR_REQUIRE_CHROMIUM").is_none(),
                    "{test}: VLAMOTOR_REQUIRE_CHROMIUM is set but no chromium or chromium-browser \
                     is on the PATH (or VLAMOTOR_CHROMIUM names none)"
                );
                eprintln!(
                    "\n*** SKIPPING {test}: no Chromium found (install `chromium`, or set \
                     VLAMOTOR_CHROMIUM). Set VLAMOTOR_REQUIRE_CHROMIUM=1 to make this fail. ***\n"
                );
                None
            }
        }
    }

    /// `VLAMOTOR_CHROMIUM`, else `chromium` or `chromium-browser` on the PATH.
    pub fn find() -> Option<Chromium> {
        if let Some(path) = std::env::var_os("VLAMOTOR_CHROMIUM") {
            let binary = PathBuf::from(path);
            return binary.is_file().then_some(Chromium { binary });
        }
        let path = std::env::var_os("PATH")?;
        for dir in std::env::split_paths(&path) {
            for name in ["chromium", "chromium-browser"] {
                let binary = dir.join(name);
                if binary.is_file() {
                    return Some(Chromium { binary });
                }
            }
        }
        None
    }

    /// The page's DOM after its scripts and load handlers ran.
    pub fn dump_dom(&self, page: &Path, scratch: &Path) -> Run {
        self.run(page, scratch, "dom", &["--dump-dom".to_string()])
    }

    /// A `width` × `height` screenshot of the page's top, written to `png`.
    pub fn screenshot(
        &self,
        page: &Path,
        png: &Path,
        width: u32,
        height: u32,
        scratch: &Path,
    ) -> Run {
        self.run(
            page,
            scratch,
            "screenshot",
            &[
                format!("--window-size={width},{height}"),
                "--hide-scrollbars".to_string(),
                format!("--screenshot={}", png.display()),
            ],
        )
    }

    /// Run headless on `page` with a fresh profile under `scratch`; output goes to files
    /// (a DOM with inlined images is larger than a pipe holds).
    fn run(&self, page: &Path, scratch: &Path, tag: &str, extra: &[String]) -> Run {
        let dir = scratch.join(format!("chromium-{tag}"));
        std::fs::create_dir_all(&dir).expect("create the Chromium scratch folder");
        let out_path = dir.join("stdout");
        let err_path = dir.join("stderr");
        let stdout = std::fs::File::create(&out_path).expect("create stdout file");
        let stderr = std::fs::File::create(&err_path).expect("create stderr file");
        let mut child = Command::new(&self.binary)
            .args([
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                "--no-first-run",
                "--no-default-browser-check",
                "--disable-extensions",
                "--enable-logging=stderr",
                "--v=0",
            ])
            .arg(format!("--user-data-dir={}", dir.join("profile").display()))
            .args(extra)
            .arg(file_url(page))
            .stdin(Stdio::null())
            .stdout(stdout)
            .stderr(stderr)
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {}: {e}", self.binary.display()));
        let start = Instant::now();
        let status = loop {
            if let Some(status) = child.try_wait().expect("wait for Chromium") {
                break status;
            }
            if start.elapsed() > TIMEOUT {
                let _ = child.kill();
                let _ = child.wait();
                panic!(
                    "Chromium ran past {TIMEOUT:?} on {}:\n{}",
                    page.display(),
                    std::fs::read_to_string(&err_path).unwrap_or_default()
                );
            }
            std::thread::sleep(Duration::from_millis(50));
        };
        let stdout = std::fs::read_to_string(&out_path).unwrap_or_default();
        let stderr = std::fs::read_to_string(&err_path).unwrap_or_default();
        assert!(
            status.success(),
            "Chromium failed ({status}) on {}:\n{stderr}",
            page.display()
        );
        let console = console_messages(&stderr);
        Run {
            stdout,
            stderr,
            console,
        }
    }
}

/// The `file://` URL of `path` (made absolute).
pub fn file_url(path: &Path) -> String {
    let path = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
    let mut url = String::from("file://");
    for c in path.to_string_lossy().chars() {
        match c {
            ' ' => url.push_str("%20"),
            '#' => url.push_str("%23"),
            '?' => url.push_str("%3F"),
            '%' => url.push_str("%25"),
            c => url.push(c),
        }
    }
    url
}

/// Console messages and uncaught errors in Chromium's log: its `INFO:CONSOLE` lines
/// (`[...:INFO:CONSOLE:12] "message", source: file:///... (12)`). Chromium logs every level
/// the same way, so any such line means the page said something.
pub fn console_messages(stderr: &str) -> Vec<String> {
    stderr
        .lines()
        .filter(|l| l.contains(":CONSOLE"))
        .map(str::to_string)
        .collect()
}

/// A script that, once the page has loaded, writes "N loaded of M" for its images into
/// `<body data-images>`, for [`loaded_images`] to read from the dumped DOM.
pub const IMAGE_PROBE: &str = "<script>window.addEventListener('load',function(){\
var all=Array.prototype.slice.call(document.images);\
var ok=all.filter(function(i){return i.complete&&i.naturalWidth>0;}).length;\
document.body.dataset.images=ok+' loaded of '+all.length;});</script>";

/// `html` with [`IMAGE_PROBE`] put before `</body>` (or at the end).
pub fn with_image_probe(html: &str) -> String {
    match html.rfind("</body>") {
        Some(at) => format!("{}{IMAGE_PROBE}{}", &html[..at], &html[at..]),
        None => format!("{html}{IMAGE_PROBE}"),
    }
}

/// `(loaded, total)` from the DOM of a page with [`IMAGE_PROBE`]; `None` when the probe
/// did not run.
pub fn loaded_images(dom: &str) -> Option<(usize, usize)> {
    let start = dom.find("data-images=\"")? + "data-images=\"".len();
    let end = dom[start..].find('"')? + start;
    let (loaded, total) = dom[start..end].split_once(" loaded of ")?;
    Some((loaded.parse().ok()?, total.parse().ok()?))
}

/// What a screenshot looks like, in numbers.
#[derive(Debug, Clone, PartialEq)]
pub struct Picture {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Distinct RGB colours.
    pub colours: usize,
    /// Share of pixels that are not near white (any channel below 235).
    pub inked: f64,
}

/// Decode a PNG (8-bit RGB or RGBA) and measure it.
pub fn inspect_png(path: &Path) -> Picture {
    let file =
        std::fs::File::open(path).unwrap_or_else(|e| panic!("cannot open {}: {e}", path.display()));
    let mut reader = png::Decoder::new(std::io::BufReader::new(file))
        .read_info()
        .unwrap_or_else(|e| panic!("{} is not a PNG: {e}", path.display()));
    let mut buf = vec![0; reader.output_buffer_size().expect("PNG size")];
    let info = reader
        .next_frame(&mut buf)
        .unwrap_or_else(|e| panic!("{} does not decode: {e}", path.display()));
    assert_eq!(info.bit_depth, png::BitDepth::Eight, "{}", path.display());
    let channels = match info.color_type {
        png::ColorType::Rgb => 3,
        png::ColorType::Rgba => 4,
        other => panic!("{}: unexpected colour type {other:?}", path.display()),
    };
    let mut colours = std::collections::HashSet::new();
    let mut inked = 0usize;
    let pixels = buf[..info.buffer_size()].chunks_exact(channels);
    let count = pixels.len();
    for p in pixels {
        colours.insert([p[0], p[1], p[2]]);
        if p[..3].iter().any(|&c| c < 235) {
            inked += 1;
        }
    }
    Picture {
        width: info.width,
        height: info.height,
        colours: colours.len(),
        inked: inked as f64 / count.max(1) as f64,
    }
}

/// The text of `<section id="ID">…</section>` in `dom`, tags removed and whitespace
/// collapsed; `None` when there is no such section.
pub fn section_text(dom: &str, id: &str) -> Option<String> {
    let start = dom.find(&format!("<section id=\"{id}\""))?;
    let end = dom[start..].find("</section>")? + start;
    let mut text = String::new();
    let mut in_tag = false;
    for c in dom[start..end].chars() {
        match c {
            '<' => in_tag = true,
            '>' => {
                in_tag = false;
                text.push(' ');
            }
            c if !in_tag => text.push(c),
            _ => {}
        }
    }
    Some(text.split_whitespace().collect::<Vec<_>>().join(" "))
}
