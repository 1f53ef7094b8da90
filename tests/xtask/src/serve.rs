//! `cargo xtask serve [--port N]`: a small static HTTP/1.1 server for `wasm/www/` on
//! 127.0.0.1 (std only). Prints `serving http://127.0.0.1:PORT/` when it is listening;
//! `--port 0` takes a free port (the Chromium test reads the URL from that line).
//!
//! GET and HEAD only, one thread per connection, `Connection: close`; paths are resolved
//! inside the folder (no `..`, no hidden files), with the MIME types browsers insist on
//! (`application/wasm` for `WebAssembly.instantiateStreaming`, `text/javascript` for modules).

use crate::web::www_dir;
use anyhow::{bail, Context, Result};
use std::io::{BufRead, BufReader, Write};
use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Default port.
pub const DEFAULT_PORT: u16 = 8080;
/// Largest request head read (bytes).
const MAX_HEAD: usize = 16 * 1024;

/// The Content-Type of a file by its extension.
pub fn mime_type(path: &Path) -> &'static str {
    match path.extension().and_then(|e| e.to_str()).unwrap_or("") {
        "html" | "htm" => "text/html; charset=utf-8",
        "js" | "mjs" => "text/javascript; charset=utf-8",
        "css" => "text/css; charset=utf-8",
        "json" => "application/json",
        "wasm" => "application/wasm",
        "png" => "image/png",
        "svg" => "image/svg+xml",
        "ico" => "image/x-icon",
        "txt" => "text/plain; charset=utf-8",
        _ => "application/octet-stream",
    }
}

/// The file under `root` that `target` (the request path) names, if it is a safe one.
pub fn resolve(root: &Path, target: &str) -> Option<PathBuf> {
    let path = target.split(['?', '#']).next().unwrap_or("");
    let mut out = root.to_path_buf();
    for part in path.split('/').filter(|p| !p.is_empty()) {
        if part.starts_with('.') || part.contains('\\') || part.contains('%') {
            return None;
        }
        out.push(part);
    }
    if path.ends_with('/') || path.is_empty() || out.is_dir() {
        out.push("index.html");
    }
    Some(out)
}

fn respond(stream: &mut TcpStream, status: &str, ctype: &str, body: &[u8], head_only: bool) {
    let head = format!(
        "HTTP/1.1 {status}\r\nContent-Type: {ctype}\r\nContent-Length: {}\r\nCache-Control: no-store\r\nConnection: close\r\n\r\n",
        body.len()
    );
    // A client that went away is not the server's problem.
    let _ = stream.write_all(head.as_bytes());
    if !head_only {
        let _ = stream.write_all(body);
    }
    let _ = stream.flush();
}

fn handle(mut stream: TcpStream, root: &Path) {
    let mut reader = BufReader::new(match stream.try_clone() {
        Ok(s) => s,
        Err(_) => return,
    });
    let mut request_line = String::new();
    if reader.read_line(&mut request_line).is_err() {
        return;
    }
    // Drain the header lines (bounded).
    let mut seen = request_line.len();
    loop {
        let mut line = String::new();
        match reader.read_line(&mut line) {
            Ok(0) | Err(_) => break,
            Ok(n) => {
                seen += n;
                if line == "\r\n" || line == "\n" || seen > MAX_HEAD {
                    break;
                }
            }
        }
    }
    let mut parts = request_line.split_whitespace();
    let (method, target) = (parts.next().unwrap_or(""), parts.next().unwrap_or(""));
    let head_only = method == "HEAD";
    if method != "GET" && !head_only {
        respond(
            &mut stream,
            "405 Method Not Allowed",
            "text/plain",
            b"GET or HEAD only\n",
            false,
        );
        return;
    }
    let Some(path) = resolve(root, target) else {
        respond(
            &mut stream,
            "403 Forbidden",
            "text/plain",
            b"forbidden path\n",
            head_only,
        );
        return;
    };
    match std::fs::read(&path) {
        Ok(body) => respond(&mut stream, "200 OK", mime_type(&path), &body, head_only),
        Err(_) => respond(
            &mut stream,
            "404 Not Found",
            "text/plain",
            b"not found\n",
            head_only,
        ),
    }
    println!("{method} {target}");
}

fn run(args: &[String]) -> Result<()> {
    let mut port = DEFAULT_PORT;
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--port" => {
                port = it
                    .next()
                    .context("--port needs a number")?
                    .parse()
                    .context("--port needs a number from 0 to 65535")?;
            }
            other => bail!("unknown argument {other:?}; usage: cargo xtask serve [--port N]"),
        }
    }
    let root = www_dir();
    if !root.join(crate::web::WASM_NAME).is_file() {
        eprintln!(
            "serve: note: {} is missing; run `cargo xtask web` first",
            root.join(crate::web::WASM_NAME).display()
        );
    }
    let listener = TcpListener::bind(("127.0.0.1", port))
        .with_context(|| format!("cannot listen on 127.0.0.1:{port}"))?;
    let addr = listener.local_addr()?;
    println!("serving http://{addr}/ (wasm/www; Ctrl-C stops)");
    std::io::stdout().flush()?;
    for stream in listener.incoming() {
        let Ok(stream) = stream else { continue };
        let root = root.clone();
        std::thread::spawn(move || handle(stream, &root));
    }
    Ok(())
}

/// Runs the task; the exit code for `main`.
pub fn main(args: &[String]) -> ExitCode {
    match run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("xtask serve: FAILED: {e:#}");
            ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_stay_inside_the_folder() {
        let root = Path::new("/srv/www");
        assert_eq!(resolve(root, "/a/b.js?x=1"), Some(root.join("a/b.js")));
        assert_eq!(resolve(root, "/"), Some(root.join("index.html")));
        assert_eq!(resolve(root, "/../etc/passwd"), None);
        assert_eq!(resolve(root, "/%2e%2e/x"), None);
        assert_eq!(resolve(root, "/.git/config"), None);
    }

    #[test]
    fn mime_types() {
        assert_eq!(mime_type(Path::new("m.wasm")), "application/wasm");
        assert!(mime_type(Path::new("a.js")).starts_with("text/javascript"));
        assert!(mime_type(Path::new("i.html")).starts_with("text/html"));
        assert_eq!(mime_type(Path::new("d.mcap")), "application/octet-stream");
    }
}
