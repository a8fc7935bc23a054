//! A session read one sweep at a time.
//!
//! [`LazySession::open`] makes one pass over the file that keeps every record but the
//! samples (of each sample block only its first-sample time), lays the recording out
//! ([`super::reader::plan`]) and checks that the chunk index can find every sweep's
//! blocks. [`LazySession::load_sweep`] then reads the chunks of one sweep's window
//! ([`IndexedSession::read_range`]) and cuts the sweep with the whole-file reader's code
//! ([`super::reader::build_sweep`]) from exactly the blocks that reader would use, so
//! every sweep is bit for bit [`super::read_session`]'s. Memory holds the layout, the
//! blocks' times (8 bytes per block) and one sweep's chunks, whatever the file's size.

use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};

use super::error::{SessionError, SessionErrorKind};
use super::index::{IndexedSession, io_err};
use super::layout::TraceSpec;
use super::reader::{Plan, TimedBlock, TopicBlocks, build_sweep, collect_with, plan};
use crate::sources::{Group, Recording, Series, SourceFormat, Sweep};

/// One trace topic: its name, spec, blocks' first-sample times (strictly ascending) and
/// its position in the index's trace list.
struct LazyTopic {
    topic: String,
    spec: TraceSpec,
    t0_ns: Vec<u64>,
    indexed: usize,
}

/// A session opened for sweep-at-a-time reading (module docs).
pub struct LazySession {
    path: PathBuf,
    indexed: IndexedSession,
    plan: Plan,
    topics: Vec<LazyTopic>,
    skeleton: Recording,
}

impl LazySession {
    /// Opens `path` (module docs). `Ok(None)` when the chunk index cannot stand in for a
    /// whole-file read: no summary or chunk index (a file cut off mid-write), records that
    /// stop at a damaged one (the whole-file read recovers what came before), a topic the
    /// summary does not list, a sample block whose log time is not its first sample's
    /// time, two blocks of one topic at the same time, or rebuilt-output attachments
    /// (their check needs every sweep's length); such a file is read whole.
    pub fn open(path: &Path) -> Result<Option<LazySession>, SessionError> {
        let indexed = IndexedSession::open(path)?;
        if !indexed.is_indexed() {
            return Ok(None);
        }
        let err = |kind| SessionError::new(path, kind);
        let file = File::open(path).map_err(io_err(path, "cannot open"))?;
        let mut c = collect_with(
            BufReader::with_capacity(1 << 16, file),
            Some(indexed.file_len()),
            false,
        )
        .map_err(err)?;
        if c.damaged || c.log_time_differs || !c.rebuilt.is_empty() {
            return Ok(None);
        }
        let plan = plan(&mut c).map_err(err)?;
        let mut topics = Vec::with_capacity(c.traces.len());
        for (id, topic, spec, blocks) in &c.traces {
            let Some(ix) = indexed.traces().iter().position(|t| t.channel_id() == *id) else {
                return Ok(None);
            };
            let t0_ns: Vec<u64> = blocks.iter().map(|b| b.t0_ns).collect();
            if t0_ns.windows(2).any(|w| w[0] >= w[1]) {
                return Ok(None);
            }
            topics.push(LazyTopic {
                topic: topic.clone(),
                spec: spec.clone(),
                t0_ns,
                indexed: ix,
            });
        }
        let skeleton = Recording {
            path: path.display().to_string(),
            format: SourceFormat::Mcap,
            groups: plan
                .groups
                .iter()
                .map(|g| Group {
                    label: g.label.clone(),
                    series: g
                        .series
                        .iter()
                        .map(|s| Series {
                            label: s.label.clone(),
                            sweeps: s
                                .sweeps
                                .iter()
                                .map(|&i| {
                                    Sweep::layout_only(
                                        plan.markers[i].label.clone(),
                                        plan.markers[i].start_ns as f64 / 1e9,
                                    )
                                })
                                .collect(),
                            amplifier: s.amplifier.clone(),
                            metadata: s.metadata.clone(),
                        })
                        .collect(),
                })
                .collect(),
            metadata: plan.metadata.clone(),
            warnings: plan.warnings.clone(),
        };
        Ok(Some(LazySession {
            path: path.to_path_buf(),
            indexed,
            plan,
            topics,
            skeleton,
        }))
    }

    /// The recording's layout and metadata: every cell, series and sweep (label, start),
    /// the sweeps without traces, rebuilt outputs or gaps ([`LazySession::load_sweep`]
    /// reads them).
    pub fn skeleton(&self) -> &Recording {
        &self.skeleton
    }

    /// Sweep `k` of series `s` of cell `g` (from 0), with the warnings its reading raised
    /// (a trace that stops, an unrecorded gap).
    pub fn load_sweep(
        &mut self,
        g: usize,
        s: usize,
        k: usize,
    ) -> Result<(Sweep, Vec<String>), SessionError> {
        let invalid =
            |what: String| SessionError::new(&self.path, SessionErrorKind::InvalidInput(what));
        let Some((pg, ps)) = self
            .plan
            .groups
            .get(g)
            .and_then(|pg| pg.series.get(s).map(|ps| (pg, ps)))
        else {
            return Err(invalid(format!("no cell {} series {}", g + 1, s + 1)));
        };
        let Some(&marker) = ps.sweeps.get(k) else {
            return Err(invalid(format!(
                "cell {} series {} has no sweep {}",
                g + 1,
                s + 1,
                k + 1
            )));
        };
        let (start, end) = self.plan.windows[marker];
        // The blocks the whole-file reader's `extract` reads for this window: from the last
        // one starting before the window to the last one starting inside it.
        let ranges: Vec<Option<(usize, usize)>> = self
            .topics
            .iter()
            .map(|t| {
                let hi = t.t0_ns.partition_point(|&x| x < end);
                let lo = t.t0_ns[..hi]
                    .partition_point(|&x| x < start)
                    .saturating_sub(1);
                (lo < hi).then_some((lo, hi))
            })
            .collect();
        let from = self
            .topics
            .iter()
            .zip(&ranges)
            .filter_map(|(t, r)| r.map(|(lo, _)| t.t0_ns[lo]))
            .min();
        let mut blocks: Vec<Vec<TimedBlock>> = self.topics.iter().map(|_| Vec::new()).collect();
        if let Some(from) = from {
            for (ix, block) in self.indexed.read_range(from, end)? {
                let Some(ti) = self.topics.iter().position(|t| t.indexed == ix) else {
                    continue;
                };
                if let Some((lo, _)) = ranges[ti]
                    && block.t0_ns >= self.topics[ti].t0_ns[lo]
                {
                    blocks[ti].push(block);
                }
            }
        }
        for (ti, t) in self.topics.iter().enumerate() {
            let want = ranges[ti].map_or(0, |(lo, hi)| hi - lo);
            if blocks[ti].len() != want {
                return Err(invalid(format!(
                    "topic {}: the chunk index gives {} sample blocks for sweep {}.{}.{}, \
                     the file's records {want}",
                    t.topic,
                    blocks[ti].len(),
                    g + 1,
                    s + 1,
                    k + 1
                )));
            }
            blocks[ti].sort_by_key(|b| b.t0_ns);
        }
        let traces: Vec<TopicBlocks<'_>> = self
            .topics
            .iter()
            .zip(&blocks)
            .map(|(t, b)| (t.topic.as_str(), &t.spec, b.as_slice()))
            .collect();
        let mut warnings = Vec::new();
        let mut used = vec![0u64; traces.len()];
        let sweep = build_sweep(
            &self.plan,
            marker,
            &pg.label,
            ps,
            &traces,
            &mut warnings,
            &mut used,
        );
        Ok((sweep, warnings))
    }
}
