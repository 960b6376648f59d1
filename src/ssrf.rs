//! Where webhooks may go: public addresses only (SSRF). A URL whose host is,
//! or resolves to, a loopback, private, link-local, unique-local, CGNAT,
//! multicast or unspecified address is refused unless the deployment allows
//! private webhooks. Checked when the job is submitted and again before each
//! delivery (DNS may have changed), and the delivery connects to the very
//! addresses that were checked.

use std::net::{IpAddr, Ipv4Addr, Ipv6Addr, SocketAddr};

/// Whether `ip` is reachable on the public internet.
pub fn is_public(ip: IpAddr) -> bool {
    match ip {
        IpAddr::V4(v4) => is_public_v4(v4),
        IpAddr::V6(v6) => match v6.to_ipv4_mapped() {
            Some(v4) => is_public_v4(v4),
            None => is_public_v6(v6),
        },
    }
}

fn is_public_v4(ip: Ipv4Addr) -> bool {
    let [a, b, ..] = ip.octets();
    !(ip.is_loopback()
        || ip.is_private()
        || ip.is_link_local()
        || ip.is_unspecified()
        || ip.is_broadcast()
        || ip.is_multicast()
        || ip.is_documentation()
        || a == 0
        // 100.64.0.0/10, carrier-grade NAT
        || (a == 100 && (64..128).contains(&b))
        // 198.18.0.0/15, benchmarking
        || (a == 198 && (18..20).contains(&b))
        // 240.0.0.0/4, reserved
        || a >= 240)
}

fn is_public_v6(ip: Ipv6Addr) -> bool {
    let first = ip.segments()[0];
    !(ip.is_loopback()
        || ip.is_unspecified()
        || ip.is_multicast()
        // fc00::/7 unique local, fe80::/10 link-local
        || (first & 0xfe00) == 0xfc00
        || (first & 0xffc0) == 0xfe80
        // 2001:db8::/32 documentation
        || (first == 0x2001 && ip.segments()[1] == 0x0db8))
}

/// Resolve `url`'s host and check every address; returns the addresses to
/// connect to, or why the URL is refused.
pub async fn resolve_checked(
    url: &reqwest::Url,
    allow_private: bool,
) -> Result<Vec<SocketAddr>, String> {
    let host = url
        .host_str()
        .ok_or_else(|| "the webhook URL has no host".to_string())?;
    let port = url
        .port_or_known_default()
        .ok_or_else(|| "the webhook URL has no port".to_string())?;
    let host = host.trim_start_matches('[').trim_end_matches(']');
    let addrs: Vec<SocketAddr> = match host.parse::<IpAddr>() {
        Ok(ip) => vec![SocketAddr::new(ip, port)],
        Err(_) => tokio::net::lookup_host((host, port))
            .await
            .map_err(|e| format!("the webhook host `{host}` does not resolve: {e}"))?
            .collect(),
    };
    if addrs.is_empty() {
        return Err(format!("the webhook host `{host}` has no address"));
    }
    if !allow_private {
        if let Some(bad) = addrs.iter().find(|a| !is_public(a.ip())) {
            return Err(format!(
                "the webhook host `{host}` resolves to {}, a loopback, private or link-local address; \
                 webhooks go to public addresses only (the operator can allow others with --allow-private-webhooks)",
                bad.ip()
            ));
        }
    }
    Ok(addrs)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loopback_private_and_link_local_addresses_are_not_public() {
        for a in [
            "127.0.0.1",
            "10.1.2.3",
            "172.16.0.1",
            "192.168.1.1",
            "169.254.169.254",
            "100.64.0.1",
            "0.0.0.0",
            "::1",
            "fe80::1",
            "fd00::1",
            "::ffff:127.0.0.1",
            "::",
        ] {
            assert!(!is_public(a.parse().unwrap()), "{a}");
        }
        for a in ["8.8.8.8", "1.1.1.1", "2606:4700:4700::1111", "172.32.0.1"] {
            assert!(is_public(a.parse().unwrap()), "{a}");
        }
    }

    #[tokio::test]
    async fn a_url_naming_a_private_address_is_refused_unless_allowed() {
        let url = reqwest::Url::parse("http://169.254.169.254/latest/meta-data").unwrap();
        let err = resolve_checked(&url, false).await.unwrap_err();
        assert!(err.contains("169.254.169.254"), "{err}");
        let ok = resolve_checked(&url, true).await.unwrap();
        assert_eq!(ok[0].port(), 80);
        let v6 = reqwest::Url::parse("https://[::1]:8443/h").unwrap();
        assert!(resolve_checked(&v6, false).await.is_err());
        let local = reqwest::Url::parse("http://localhost:9/h").unwrap();
        assert!(resolve_checked(&local, false).await.is_err());
    }
}
