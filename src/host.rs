//! The machine a timing was taken on, for every file that records one (timing.json, `usf
//! bench`'s lines): timings of two hosts do not compare, and the same code's ratios differ
//! by host (BENCHMARKS.md: a big box 1.7–1.8× the small one on one EPYC family, 2.9–3.7× on
//! another), so a figure without its host cannot be read.

use serde_json::{Value, json};

/// The CPU (as /proc/cpuinfo and /sys name it), the cores this process may use, the
/// date (UTC) and the code: `{"cpu": {...}, "date": "2026-12-24T14:27:39Z", "code": ...}`.
pub fn describe() -> Value {
    let info = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let field = |key: &str| {
        info.lines()
            .find_map(|l| {
                let (k, v) = l.split_once(':')?;
                (k.trim() == key).then(|| v.trim().to_string())
            })
            .unwrap_or_else(|| "unknown".into())
    };
    let logical = info.lines().filter(|l| l.starts_with("processor")).count();
    json!({
        "cpu": {
            "model_name": field("model name"),
            "family": field("cpu family"),
            "model": field("model"),
            "stepping": field("stepping"),
            "logical_cpus": logical,
            "usable_cpus": std::thread::available_parallelism().map_or(1, |n| n.get()),
            "caches": caches(),
        },
        "date": utc_now(),
        "code": crate::CODE,
    })
}

/// CPU 0's caches: "L1d 48K", "L1i 32K", "L2 1024K", "L3 32768K (shared by 2)".
fn caches() -> Vec<String> {
    let base = std::path::Path::new("/sys/devices/system/cpu/cpu0/cache");
    let mut out = Vec::new();
    for i in 0..8 {
        let dir = base.join(format!("index{i}"));
        let read = |f: &str| std::fs::read_to_string(dir.join(f)).map(|s| s.trim().to_string());
        let (Ok(level), Ok(kind), Ok(size)) = (read("level"), read("type"), read("size")) else {
            break;
        };
        let suffix = match kind.as_str() {
            "Data" => "d",
            "Instruction" => "i",
            _ => "",
        };
        let shared = read("shared_cpu_list")
            .ok()
            .map(|l| cpus_in(&l))
            .filter(|&n| n > 1)
            .map_or(String::new(), |n| format!(" (shared by {n})"));
        out.push(format!("L{level}{suffix} {size}{shared}"));
    }
    out
}

/// How many CPUs a list like "0-3,8" names.
fn cpus_in(list: &str) -> usize {
    list.split(',')
        .filter(|p| !p.is_empty())
        .map(|p| match p.split_once('-') {
            Some((a, b)) => match (a.parse::<usize>(), b.parse::<usize>()) {
                (Ok(a), Ok(b)) if b >= a => b - a + 1,
                _ => 1,
            },
            None => 1,
        })
        .sum()
}

/// The wall clock's date and time in UTC, ISO 8601 to the second.
pub fn utc_now() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    utc(secs)
}

fn utc(secs: u64) -> String {
    let (days, rest) = (secs / 86_400, secs % 86_400);
    // Days since 1970-01-01 to a civil date (H. Hinnant's algorithm).
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}Z",
        rest / 3600,
        rest % 3600 / 60,
        rest % 60
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dates_and_cpu_lists_read_as_written() {
        assert_eq!(utc(0), "1970-01-01T00:00:00Z");
        // 2026-12-24 14:27:39 UTC, and a leap day.
        assert_eq!(utc(1_798_122_459), "2026-12-24T14:27:39Z");
        assert_eq!(utc(951_782_400), "2000-02-29T00:00:00Z");
        assert_eq!(cpus_in("0-3,8"), 5);
        assert_eq!(cpus_in("1"), 1);
        let d = describe();
        assert!(d["cpu"]["model_name"].is_string() && d["date"].is_string());
        assert!(d["cpu"]["logical_cpus"].as_u64().unwrap() >= 1);
    }
}
