//! Latency histograms of a loop (HdrHistogram), their classic `.hgrm`
//! percentile text, and HdrHistogram interval logs.
//!
//! A [`Latency`] allocates its buckets when created; `record` never allocates,
//! so it is safe in the loop.

use std::io::Write;
use std::path::Path;

use npd_protocol::run_dir::{hgrm_in, hlog_in};
use std::time::{Duration, SystemTime};

use base64::Engine as _;
use hdrhistogram::Histogram;
use hdrhistogram::serialization::interval_log::{
    IntervalLogIterator, IntervalLogWriterBuilder, LogEntry, Tag,
};
use hdrhistogram::serialization::{Deserializer, V2DeflateSerializer};
use serde::{Deserialize, Serialize};

/// Highest recordable value: 60 s in ns; larger values are clamped.
pub const MAX_NS: u64 = 60_000_000_000;

/// One named latency distribution, values in ns.
#[derive(Debug, Clone)]
pub struct Latency {
    /// File stem and label, e.g. `plant_wake_late`.
    pub name: String,
    /// The distribution.
    pub hist: Histogram<u64>,
}

impl Latency {
    /// An empty histogram from 1 ns to 60 s with 3 significant digits.
    pub fn new(name: impl Into<String>) -> Latency {
        Latency {
            name: name.into(),
            hist: Histogram::new_with_bounds(1, MAX_NS, 3).expect("constant bounds are valid"),
        }
    }

    /// Records a value in ns (clamped to the range; never allocates).
    pub fn record(&mut self, ns: u64) {
        self.hist.saturating_record(ns);
    }

    /// The summary percentiles.
    pub fn percentiles(&self) -> Percentiles {
        Percentiles::of(&self.hist)
    }

    /// Writes `DIR/NAME.hgrm` and `DIR/NAME.hlog` (a run's `DIR` is
    /// [`npd_protocol::RunDir::latency`]).
    pub fn write_files(
        &self,
        dir: &Path,
        start: SystemTime,
        length: Duration,
    ) -> std::io::Result<()> {
        std::fs::create_dir_all(dir)?;
        let mut f = std::io::BufWriter::new(std::fs::File::create(hgrm_in(dir, &self.name))?);
        write_hgrm(&self.hist, &mut f, 1000.0)?;
        f.flush()?;
        let mut f = std::io::BufWriter::new(std::fs::File::create(hlog_in(dir, &self.name))?);
        write_hlog(&self.hist, &mut f, &self.name, start, length)?;
        f.flush()
    }
}

/// Summary of a distribution, ns.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Percentiles {
    /// Number of values.
    pub count: u64,
    /// Smallest.
    pub min: u64,
    /// Median.
    pub p50: u64,
    /// 90th percentile.
    pub p90: u64,
    /// 99th.
    pub p99: u64,
    /// 99.9th.
    pub p999: u64,
    /// 99.99th.
    pub p9999: u64,
    /// Largest.
    pub max: u64,
}

impl Percentiles {
    /// Summarises `h`.
    pub fn of(h: &Histogram<u64>) -> Percentiles {
        if h.is_empty() {
            return Percentiles::default();
        }
        Percentiles {
            count: h.len(),
            min: h.min(),
            p50: h.value_at_quantile(0.5),
            p90: h.value_at_quantile(0.9),
            p99: h.value_at_quantile(0.99),
            p999: h.value_at_quantile(0.999),
            p9999: h.value_at_quantile(0.9999),
            max: h.max(),
        }
    }
}

/// Writes the classic HdrHistogram percentile distribution (Java's
/// `outputPercentileDistribution`, 5 ticks per half distance), values
/// divided by `scale` (1000: ns → µs).
pub fn write_hgrm(h: &Histogram<u64>, out: &mut impl Write, scale: f64) -> std::io::Result<()> {
    let sig = h.sigfig() as usize;
    writeln!(
        out,
        "{:>12} {:>14} {:>10} {:>14}\n",
        "Value", "Percentile", "TotalCount", "1/(1-Percentile)"
    )?;
    let mut total: u64 = 0;
    for v in h.iter_quantiles(5) {
        total += v.count_since_last_iteration();
        let q = v.quantile_iterated_to();
        let val = v.value_iterated_to() as f64 / scale;
        if q < 1.0 {
            writeln!(
                out,
                "{:12.sig$} {:2.12} {:10} {:14.2}",
                val,
                q,
                total,
                1.0 / (1.0 - q)
            )?;
        } else {
            writeln!(out, "{:12.sig$} {:2.12} {:10}", val, q, total)?;
        }
    }
    let (mean, sd) = if h.is_empty() {
        (0.0, 0.0)
    } else {
        (h.mean(), h.stdev())
    };
    writeln!(
        out,
        "#[Mean    = {:12.sig$}, StdDeviation   = {:12.sig$}]",
        mean / scale,
        sd / scale
    )?;
    writeln!(
        out,
        "#[Max     = {:12.sig$}, Total count    = {:12}]",
        h.max() as f64 / scale,
        h.len()
    )?;
    let sub_buckets = (2 * 10u64.pow(u32::from(h.sigfig()))).next_power_of_two();
    writeln!(
        out,
        "#[Buckets = {:12}, SubBuckets     = {:12}]",
        h.buckets(),
        sub_buckets
    )
}

/// Writes `h` as a one-interval HdrHistogram interval log (`.hlog`).
pub fn write_hlog(
    h: &Histogram<u64>,
    out: &mut impl Write,
    tag: &str,
    start: SystemTime,
    length: Duration,
) -> std::io::Result<()> {
    let mut ser = V2DeflateSerializer::new();
    let mut w = IntervalLogWriterBuilder::new()
        .add_comment("[Histogram log format version 1.3]")
        .add_comment(&format!("[npd-rt latency {tag}, values in ns]"))
        .with_start_time(start)
        .with_base_time(start)
        .with_max_value_divisor(1.0)
        .begin_log_with(out, &mut ser)?;
    w.write_histogram(h, Duration::ZERO, length, Tag::new(tag))
        .map_err(|e| std::io::Error::other(format!("{e:?}")))
}

/// Reads every interval of an interval log and adds them into one histogram.
pub fn read_hlog(bytes: &[u8]) -> Result<Histogram<u64>, String> {
    let mut de = Deserializer::new();
    let mut total: Option<Histogram<u64>> = None;
    for entry in IntervalLogIterator::new(bytes) {
        if let LogEntry::Interval(ilh) = entry.map_err(|e| format!("{e:?}"))? {
            let raw = base64::engine::general_purpose::STANDARD
                .decode(ilh.encoded_histogram())
                .map_err(|e| e.to_string())?;
            let h: Histogram<u64> = de
                .deserialize(&mut &raw[..])
                .map_err(|e| format!("{e:?}"))?;
            match &mut total {
                None => total = Some(h),
                Some(t) => t.add(&h).map_err(|e| format!("{e:?}"))?,
            }
        }
    }
    total.ok_or_else(|| "no interval in the log".to_owned())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hgrm_has_the_classic_layout_and_totals() {
        let mut l = Latency::new("t");
        for v in 1..=1000u64 {
            l.record(v * 1000);
        }
        let mut out = Vec::new();
        write_hgrm(&l.hist, &mut out, 1000.0).unwrap();
        let text = String::from_utf8(out).unwrap();
        let mut lines = text.lines();
        assert_eq!(
            lines.next().unwrap(),
            "       Value     Percentile TotalCount 1/(1-Percentile)"
        );
        assert_eq!(lines.next().unwrap(), "");
        let last_row = text.lines().rfind(|l| !l.starts_with('#')).unwrap();
        assert!(
            last_row.contains("1.000000000000") && last_row.trim_end().ends_with("1000"),
            "{last_row}"
        );
        assert!(text.contains("Total count    =         1000]"), "{text}");
    }

    #[test]
    fn hlog_round_trips() {
        let mut l = Latency::new("rt");
        for v in [5u64, 50, 500, 5000, 50_000] {
            l.record(v);
        }
        let mut out = Vec::new();
        write_hlog(
            &l.hist,
            &mut out,
            "rt",
            SystemTime::now(),
            Duration::from_secs(1),
        )
        .unwrap();
        let text = String::from_utf8(out.clone()).unwrap();
        assert!(
            text.starts_with("#[Histogram log format version 1.3]"),
            "{text}"
        );
        let back = read_hlog(&out).unwrap();
        assert_eq!(back.len(), 5);
        assert_eq!(Percentiles::of(&back), l.percentiles());
    }

    #[test]
    fn percentiles_of_empty_are_zero() {
        assert_eq!(Latency::new("e").percentiles(), Percentiles::default());
    }
}
