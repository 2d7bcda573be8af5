//! [`Telemetry`] as bytes for a network: explicit little-endian fields,
//! so that a sample means the same on machines whose layout or byte order
//! differ (the shared-memory sample is `repr(C)` in the host's order).
//!
//! Layout: the 4-byte [`MAGIC`] (its last byte is the format's version),
//! `seq` u64, `kind` u32, `len` u32, `len` values f64, `run_state` u32,
//! `published_unix_ns` u64, three processes (`pid`, `state`, `restarts` u32, `cpu_percent` f32) and
//! five latency briefs (`count`, `misses` u64, `p50_us`, `p99_us`,
//! `max_us` f32). Values are bit-exact, NaN included.

use crate::samples::{LatencyBrief, ProcInfo, Telemetry, TELEMETRY_VALUES};

/// `mgT` and version 2 (version 1 had no `published_unix_ns`).
pub const MAGIC: [u8; 4] = *b"mgT\x02";

const HEAD: usize = 4 + 8 + 4 + 4;
const TAIL: usize = 4 + 8 + 3 * 16 + 5 * 28;

/// The encoded size of a sample with `len` values.
pub const fn encoded_len(len: usize) -> usize {
    HEAD + 8 * len + TAIL
}

/// Why bytes are not a telemetry sample.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WireError {
    #[error("not a maglev telemetry sample (it starts with {0:02x?}, not {MAGIC:02x?}): is the other side a maglev bridge of the same version?")]
    Magic([u8; 4]),
    #[error("a telemetry sample of {got} bytes, where its {len} values need {want}")]
    Length { got: usize, len: usize, want: usize },
    #[error("a telemetry sample with {0} values, more than the {TELEMETRY_VALUES} a sample holds")]
    TooMany(u32),
}

/// Appends `t` to `out`.
pub fn encode(t: &Telemetry, out: &mut Vec<u8>) {
    let len = (t.len as usize).min(TELEMETRY_VALUES);
    out.reserve(encoded_len(len));
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&t.seq.to_le_bytes());
    out.extend_from_slice(&t.kind.to_le_bytes());
    out.extend_from_slice(&(len as u32).to_le_bytes());
    for v in &t.values[..len] {
        out.extend_from_slice(&v.to_bits().to_le_bytes());
    }
    out.extend_from_slice(&t.run_state.to_le_bytes());
    out.extend_from_slice(&t.published_unix_ns.to_le_bytes());
    for p in &t.procs {
        out.extend_from_slice(&p.pid.to_le_bytes());
        out.extend_from_slice(&p.state.to_le_bytes());
        out.extend_from_slice(&p.restarts.to_le_bytes());
        out.extend_from_slice(&p.cpu_percent.to_bits().to_le_bytes());
    }
    for b in &t.latency {
        out.extend_from_slice(&b.count.to_le_bytes());
        out.extend_from_slice(&b.misses.to_le_bytes());
        out.extend_from_slice(&b.p50_us.to_bits().to_le_bytes());
        out.extend_from_slice(&b.p99_us.to_bits().to_le_bytes());
        out.extend_from_slice(&b.max_us.to_bits().to_le_bytes());
    }
}

/// Reads fixed-size fields off the front of a checked slice.
struct Fields<'a>(&'a [u8]);

impl Fields<'_> {
    fn take<const N: usize>(&mut self) -> [u8; N] {
        let (head, rest) = self.0.split_at(N);
        self.0 = rest;
        let mut a = [0; N];
        a.copy_from_slice(head);
        a
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take())
    }
    fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.take())
    }
    fn f32(&mut self) -> f32 {
        f32::from_bits(self.u32())
    }
    fn f64(&mut self) -> f64 {
        f64::from_bits(self.u64())
    }
}

/// The sample `bytes` encode; values past its `len` are NaN, as in a
/// fresh [`Telemetry`].
pub fn decode(bytes: &[u8]) -> Result<Telemetry, WireError> {
    if bytes.len() < HEAD {
        let mut start = [0; 4];
        let n = bytes.len().min(4);
        start[..n].copy_from_slice(&bytes[..n]);
        if start != MAGIC {
            return Err(WireError::Magic(start));
        }
        return Err(WireError::Length {
            got: bytes.len(),
            len: 0,
            want: encoded_len(0),
        });
    }
    let mut f = Fields(bytes);
    let magic: [u8; 4] = f.take();
    if magic != MAGIC {
        return Err(WireError::Magic(magic));
    }
    let mut t = Telemetry {
        seq: f.u64(),
        kind: f.u32(),
        ..Telemetry::default()
    };
    let len = f.u32();
    if len as usize > TELEMETRY_VALUES {
        return Err(WireError::TooMany(len));
    }
    let want = encoded_len(len as usize);
    if bytes.len() != want {
        return Err(WireError::Length {
            got: bytes.len(),
            len: len as usize,
            want,
        });
    }
    t.len = len;
    for v in &mut t.values[..len as usize] {
        *v = f.f64();
    }
    t.run_state = f.u32();
    t.published_unix_ns = f.u64();
    for p in &mut t.procs {
        *p = ProcInfo {
            pid: f.u32(),
            state: f.u32(),
            restarts: f.u32(),
            cpu_percent: f.f32(),
        };
    }
    for b in &mut t.latency {
        *b = LatencyBrief {
            count: f.u64(),
            misses: f.u64(),
            p50_us: f.f32(),
            p99_us: f.f32(),
            max_us: f.f32(),
            _pad: 0,
        };
    }
    Ok(t)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(len: u32, seed: u64) -> Telemetry {
        // Bit patterns from a fixed LCG: NaNs, infinities and subnormals
        // turn up among them.
        let mut x = seed;
        let mut next = || {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            x
        };
        let mut t = Telemetry {
            seq: next(),
            kind: next() as u32,
            len,
            run_state: next() as u32,
            published_unix_ns: next(),
            ..Telemetry::default()
        };
        for v in &mut t.values[..len as usize] {
            *v = f64::from_bits(next());
        }
        for p in &mut t.procs {
            *p = ProcInfo {
                pid: next() as u32,
                state: next() as u32,
                restarts: next() as u32,
                cpu_percent: f32::from_bits(next() as u32),
            };
        }
        for b in &mut t.latency {
            *b = LatencyBrief {
                count: next(),
                misses: next(),
                p50_us: f32::from_bits(next() as u32),
                p99_us: f32::from_bits(next() as u32),
                max_us: f32::from_bits(next() as u32),
                _pad: 0,
            };
        }
        t
    }

    /// Equal bit for bit (`==` would call NaN unequal to itself).
    fn same(a: &Telemetry, b: &Telemetry) -> bool {
        let bits = |t: &Telemetry| {
            let mut v = Vec::new();
            encode(t, &mut v);
            v
        };
        bits(a) == bits(b)
            && a.values()
                .iter()
                .zip(b.values())
                .all(|(x, y)| x.to_bits() == y.to_bits())
    }

    #[test]
    fn samples_round_trip_bit_for_bit_at_every_length() {
        for len in 0..=TELEMETRY_VALUES as u32 {
            for seed in 0..50 {
                let t = sample(len, seed * 31 + u64::from(len));
                let mut bytes = Vec::new();
                encode(&t, &mut bytes);
                assert_eq!(bytes.len(), encoded_len(len as usize));
                let back = decode(&bytes).unwrap();
                assert!(same(&t, &back), "len {len} seed {seed}");
                assert!(back.values[len as usize..].iter().all(|v| v.is_nan()));
            }
        }
    }

    #[test]
    fn the_layout_is_little_endian_and_fixed() {
        let mut t = Telemetry {
            seq: 0x0102_0304_0506_0708,
            kind: 2,
            len: 1,
            published_unix_ns: 0x1112_1314_1516_1718,
            ..Telemetry::default()
        };
        t.values[0] = 1.5;
        let mut bytes = Vec::new();
        encode(&t, &mut bytes);
        assert_eq!(&bytes[..4], b"mgT\x02");
        assert_eq!(&bytes[4..12], &[8, 7, 6, 5, 4, 3, 2, 1]);
        assert_eq!(&bytes[12..16], &[2, 0, 0, 0]);
        assert_eq!(&bytes[16..20], &[1, 0, 0, 0]);
        assert_eq!(&bytes[20..28], &1.5f64.to_le_bytes());
        assert_eq!(
            &bytes[32..40],
            &[0x18, 0x17, 0x16, 0x15, 0x14, 0x13, 0x12, 0x11]
        );
        assert_eq!(bytes.len(), 20 + 8 + 4 + 8 + 48 + 140);
        let mut older = bytes.clone();
        older[3] = 1;
        assert!(
            matches!(decode(&older), Err(WireError::Magic(_))),
            "version 1 is another layout"
        );
    }

    #[test]
    fn foreign_truncated_and_padded_bytes_are_refused_by_name() {
        let t = sample(5, 7);
        let mut bytes = Vec::new();
        encode(&t, &mut bytes);
        let e = decode(b"{\"t_s\": 1}").unwrap_err();
        assert!(matches!(e, WireError::Magic(_)), "{e}");
        assert!(e.to_string().contains("not a maglev telemetry sample"));
        assert!(matches!(decode(b"mg"), Err(WireError::Magic(_))));
        assert!(matches!(
            decode(&bytes[..10]),
            Err(WireError::Length { .. })
        ));
        let e = decode(&bytes[..bytes.len() - 1]).unwrap_err();
        assert!(e.to_string().contains("need"), "{e}");
        let mut longer = bytes.clone();
        longer.push(0);
        assert!(matches!(decode(&longer), Err(WireError::Length { .. })));
        let mut many = bytes.clone();
        many[16..20].copy_from_slice(&(TELEMETRY_VALUES as u32 + 1).to_le_bytes());
        assert_eq!(
            decode(&many).unwrap_err(),
            WireError::TooMany(TELEMETRY_VALUES as u32 + 1)
        );
        assert!(decode(&[]).is_err());
    }
}
