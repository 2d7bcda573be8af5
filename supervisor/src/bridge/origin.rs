//! Which web pages may open the Foxglove WebSocket. A browser lets any page
//! connect to `ws://127.0.0.1:8765` and sends the page's `Origin` with
//! the handshake (CORS does not cover WebSocket upgrades), so without this
//! check any page the operator visits could read the stack's telemetry
//! and take the server's client slots.
//!
//! Allowed without asking: a client that sends no `Origin` (not a browser:
//! the Foxglove desktop app's native socket, Python, `websocat`), a page
//! served from this host (`localhost`, `127.0.0.0/8`, `[::1]`), and the
//! Foxglove web app ([`FOXGLOVE_APP`]). Any other page only with
//! `--foxglove-origin ORIGIN` (or `*`, any page).

use anyhow::{bail, Result};

/// The Foxglove web app, the page the server is there for.
pub const FOXGLOVE_APP: &str = "https://app.foxglove.dev";

/// The pages a server allows besides the defaults.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Origins {
    any: bool,
    allowed: Vec<String>,
}

impl Origins {
    /// `--foxglove-origin` values: `*`, or `SCHEME://HOST[:PORT]` as a
    /// browser sends it (no path, no trailing slash).
    pub fn parse(values: &[String]) -> Result<Origins> {
        let mut o = Origins::default();
        for v in values {
            if v == "*" {
                o.any = true;
                continue;
            }
            let Some((scheme, rest)) = v.split_once("://") else {
                bail!("--foxglove-origin '{v}': not an origin; give SCHEME://HOST[:PORT] as the browser sends it (e.g. https://studio.example.com), or * for any page");
            };
            if scheme.is_empty() || rest.is_empty() || rest.contains('/') {
                bail!("--foxglove-origin '{v}': an origin has a scheme and a host and no path (e.g. https://studio.example.com), or is * for any page");
            }
            o.allowed.push(v.to_ascii_lowercase());
        }
        Ok(o)
    }

    /// Whether a handshake with this `Origin` header (`None`: none sent)
    /// is served.
    pub fn allows(&self, origin: Option<&str>) -> bool {
        let Some(origin) = origin else { return true };
        let origin = origin.trim().to_ascii_lowercase();
        self.any
            || origin == FOXGLOVE_APP
            || loopback_page(&origin)
            || self.allowed.contains(&origin)
    }

    /// The `--foxglove-origin` flags that ask for these again (for the
    /// bridge process a run starts).
    pub fn flags(&self) -> Vec<String> {
        let mut f = Vec::new();
        if self.any {
            f.extend(["--foxglove-origin".to_string(), "*".to_string()]);
        }
        for a in &self.allowed {
            f.extend(["--foxglove-origin".to_string(), a.clone()]);
        }
        f
    }
}

/// `http(s)://HOST[:PORT]` with HOST `localhost`, in 127.0.0.0/8 or
/// `[::1]`: a page served from this host. `null` (a local file, a
/// sandboxed frame) is not one.
fn loopback_page(origin: &str) -> bool {
    let Some(rest) = origin
        .strip_prefix("http://")
        .or_else(|| origin.strip_prefix("https://"))
    else {
        return false;
    };
    let host = if let Some(v6) = rest.strip_prefix('[') {
        match v6.split_once(']') {
            Some((h, port)) if port.is_empty() || port.starts_with(':') => {
                return h
                    .parse::<std::net::Ipv6Addr>()
                    .is_ok_and(|a| a.is_loopback());
            }
            _ => return false,
        }
    } else {
        rest.split_once(':').map_or(rest, |(h, _)| h)
    };
    host == "localhost"
        || host
            .parse::<std::net::Ipv4Addr>()
            .is_ok_and(|a| a.is_loopback())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loopback_pages_the_foxglove_app_and_non_browsers_are_served() {
        let o = Origins::default();
        for origin in [
            None,
            Some("http://localhost:3000"),
            Some("http://LOCALHOST"),
            Some("https://127.0.0.1:8080"),
            Some("http://127.8.9.1"),
            Some("http://[::1]:5173"),
            Some("https://app.foxglove.dev"),
        ] {
            assert!(o.allows(origin), "{origin:?}");
        }
    }

    #[test]
    fn other_pages_are_refused_unless_allowed() {
        let o = Origins::default();
        for origin in [
            "https://evil.example",
            "http://localhost.evil.example",
            "http://127.0.0.1.evil.example",
            "http://[::2]:80",
            "null",
            "file://",
            "https://app.foxglove.dev.evil.example",
            "ws://localhost",
        ] {
            assert!(!o.allows(Some(origin)), "{origin}");
        }
        let o = Origins::parse(&["https://Studio.Example.com".into()]).unwrap();
        assert!(o.allows(Some("https://studio.example.com")));
        assert!(!o.allows(Some("https://studio.example.com:8443")));
        let any = Origins::parse(&["*".into()]).unwrap();
        assert!(any.allows(Some("https://evil.example")));
        assert_eq!(
            Origins::parse(&any.flags()[1..]).unwrap(),
            any,
            "flags round-trip"
        );
    }

    #[test]
    fn a_malformed_origin_is_refused_by_name() {
        for bad in [
            "studio.example.com",
            "https://",
            "https://a.example/path",
            "://x",
        ] {
            let e = Origins::parse(&[bad.to_string()]).unwrap_err().to_string();
            assert!(e.contains(bad) && e.contains("--foxglove-origin"), "{e}");
        }
    }
}
