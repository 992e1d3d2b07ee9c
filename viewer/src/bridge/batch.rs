//! What the bridge logs, buffered per entity and sent as columns
//! (`RecordingStream::send_columns`): one Rerun chunk per entity and batch instead of one
//! `log` call per value and message. Rerun's cost is per chunk (tens of µs each to batch,
//! encode and write on a 2-core machine), so the number of chunks is what the bridge keeps
//! small.
//!
//! - [`ScalarRows`]: the scalar series. A series is registered once (its entity path built then);
//!   pushing a row copies the values into buffers that keep their capacity from one batch to
//!   the next, so a message allocates nothing once the first batch has been sent.
//! - [`Frames`]: the scene's archetypes, serialized when a frame is drawn (at the scene
//!   rate), their arrays kept per entity and component until the batch is sent.
//!
//! A batch closes when both [`BridgeParams::batch_period_s`](super::BridgeParams) of
//! simulated time and as much wall-clock time have passed since its first row: a live run
//! sends every period, a run faster than real time (in process, or a replay) does not make
//! more chunks per second than a live one. Rows keep the message stamps on the
//! [`TIMELINE`](crate::TIMELINE) timeline, so the recording has the same entities with the
//! same rows as one `log` per value would give.

use std::collections::HashMap;
use std::time::{Duration, Instant};

use rerun::external::arrow;
use rerun::{AsComponents, ComponentDescriptor, EntityPath, Scalars, SerializedComponentColumn, TimeColumn};

use crate::{TIMELINE, ViewerError};

/// A registered series.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct SeriesId(usize);

#[derive(Debug)]
struct Series {
    path: EntityPath,
    /// Values per row (a scalar series: 1; joint series: the joint count).
    width: usize,
    times_ns: Vec<i64>,
    values: Vec<f64>,
}

/// The buffered scalars of a bridge.
#[derive(Debug)]
pub(super) struct ScalarRows {
    series: Vec<Series>,
    by_path: HashMap<String, SeriesId>,
    period_ns: u64,
    /// Stamp and wall-clock time of the first row since the last send.
    first: Option<(u64, Instant)>,
    /// Rows buffered since the last send.
    rows: usize,
    /// Batches sent.
    sent: u64,
}

impl ScalarRows {
    /// Buffers that are sent every `period_ns` of stamp time.
    pub(super) fn new(period_ns: u64) -> Self {
        Self { series: Vec::new(), by_path: HashMap::new(), period_ns, first: None, rows: 0, sent: 0 }
    }

    /// The series at `path`, registered now with `width` values per row if it is new.
    pub(super) fn series(&mut self, path: &str, width: usize) -> SeriesId {
        if let Some(id) = self.by_path.get(path) {
            return *id;
        }
        let id = SeriesId(self.series.len());
        self.series.push(Series {
            path: EntityPath::from(path),
            width,
            times_ns: Vec::with_capacity(FIRST_ROWS),
            values: Vec::with_capacity(FIRST_ROWS * width),
        });
        self.by_path.insert(path.to_string(), id);
        id
    }

    /// A row of `id` at `stamp_ns`. The values must be the series' width (they are
    /// checked: a row of another width is refused with both counts).
    pub(super) fn push(
        &mut self,
        id: SeriesId,
        stamp_ns: u64,
        values: impl ExactSizeIterator<Item = f64>,
    ) -> Result<(), ViewerError> {
        let s = &mut self.series[id.0];
        if values.len() != s.width {
            return Err(ViewerError::Mismatch(format!(
                "{}: a row of {} values, the series has {}",
                s.path,
                values.len(),
                s.width
            )));
        }
        s.times_ns.push(i64::try_from(stamp_ns).unwrap_or(i64::MAX));
        s.values.extend(values);
        self.opened(stamp_ns);
        Ok(())
    }

    /// A row kept elsewhere (a scene frame) was added at `stamp_ns`: it counts towards
    /// closing the batch.
    pub(super) fn touch(&mut self, stamp_ns: u64) {
        self.opened(stamp_ns);
    }

    /// A row was added at `stamp_ns`.
    fn opened(&mut self, stamp_ns: u64) {
        if self.first.is_none() {
            self.first = Some((stamp_ns, Instant::now()));
        }
        self.rows += 1;
    }

    /// A one-value row.
    pub(super) fn push1(&mut self, id: SeriesId, stamp_ns: u64, value: f64) -> Result<(), ViewerError> {
        self.push(id, stamp_ns, std::iter::once(value))
    }

    /// Whether a row stamped `stamp_ns` closes the batch: a period of stamp time and of
    /// wall-clock time since its first row, or time went back (a restarted simulator), or
    /// [`MAX_ROWS`] rows buffered.
    pub(super) fn due(&self, stamp_ns: u64) -> bool {
        self.first.is_some_and(|(f, wall)| {
            stamp_ns < f
                || self.rows >= MAX_ROWS
                || (stamp_ns - f >= self.period_ns && wall.elapsed() >= Duration::from_nanos(self.period_ns))
        })
    }

    /// Batches sent so far.
    pub(super) fn sent(&self) -> u64 {
        self.sent
    }

    /// Send every buffered row to `rec` (one chunk per series that has rows), and empty the
    /// buffers (keeping their capacity).
    pub(super) fn send(&mut self, rec: &rerun::RecordingStream) -> Result<(), ViewerError> {
        if self.rows == 0 {
            return Ok(());
        }
        for s in self.series.iter_mut().filter(|s| !s.times_ns.is_empty()) {
            let rows = s.times_ns.len();
            let times = TimeColumn::new_duration_nanos(TIMELINE, s.times_ns.iter().copied());
            let columns = Scalars::new(s.values.iter().copied())
                .columns(std::iter::repeat_n(s.width, rows))
                .map_err(|e| ViewerError::Rerun(format!("{}: {e}", s.path)))?;
            rec.send_columns(s.path.clone(), [times], columns)?;
            s.times_ns.clear();
            s.values.clear();
            // Room for a batch twice this long: batches differ by a few rows (the wall-clock
            // condition), and growing would allocate inside a message.
            s.times_ns.reserve(2 * rows);
            s.values.reserve(2 * rows * s.width);
        }
        self.first = None;
        self.rows = 0;
        self.sent += 1;
        Ok(())
    }
}

/// Rows a series has room for when registered.
const FIRST_ROWS: usize = 64;

/// Rows buffered at most before a batch is sent whatever the time (bounds the memory of a
/// run much faster than real time).
const MAX_ROWS: usize = 200_000;

/// One entity of the scene: its frames' stamps and, per component, each frame's array
/// (`None` in a frame that did not have the component).
#[derive(Debug)]
struct FrameSeries {
    path: EntityPath,
    times_ns: Vec<i64>,
    components: Vec<(ComponentDescriptor, Vec<Option<arrow::array::ArrayRef>>)>,
}

/// The scene's archetypes of the current batch, per entity.
#[derive(Debug, Default)]
pub(super) struct Frames {
    entities: Vec<FrameSeries>,
    by_path: HashMap<String, usize>,
}

impl Frames {
    /// `archetype` at `path`, as drawn at `stamp_ns`.
    pub(super) fn log(&mut self, path: &str, stamp_ns: u64, archetype: &dyn AsComponents) {
        let k = match self.by_path.get(path) {
            Some(k) => *k,
            None => {
                self.entities.push(FrameSeries {
                    path: EntityPath::from(path),
                    times_ns: Vec::new(),
                    components: Vec::new(),
                });
                self.by_path.insert(path.to_string(), self.entities.len() - 1);
                self.entities.len() - 1
            }
        };
        let e = &mut self.entities[k];
        let row = e.times_ns.len();
        e.times_ns.push(i64::try_from(stamp_ns).unwrap_or(i64::MAX));
        for b in archetype.as_serialized_batches() {
            let c = match e.components.iter().position(|(d, _)| *d == b.descriptor) {
                Some(c) => c,
                None => {
                    e.components.push((b.descriptor.clone(), Vec::new()));
                    e.components.len() - 1
                }
            };
            let arrays = &mut e.components[c].1;
            arrays.resize(row, None);
            arrays.push(Some(b.array));
        }
    }

    /// Frames buffered.
    pub(super) fn rows(&self) -> usize {
        self.entities.iter().map(|e| e.times_ns.len()).sum()
    }

    /// Send every buffered frame to `rec`, one chunk per entity.
    pub(super) fn send(&mut self, rec: &rerun::RecordingStream) -> Result<(), ViewerError> {
        for e in self.entities.iter_mut().filter(|e| !e.times_ns.is_empty()) {
            let rows = e.times_ns.len();
            let mut columns = Vec::with_capacity(e.components.len());
            for (descriptor, arrays) in &mut e.components {
                arrays.resize(rows, None);
                columns
                    .push(column(descriptor, arrays).map_err(|err| ViewerError::Rerun(format!("{}: {err}", e.path)))?);
                arrays.clear();
            }
            let times = TimeColumn::new_duration_nanos(TIMELINE, e.times_ns.iter().copied());
            rec.send_columns(e.path.clone(), [times], columns)?;
            e.times_ns.clear();
        }
        Ok(())
    }
}

/// One component's column: the frames' arrays concatenated, one list entry per frame (null
/// where the frame did not have it).
fn column(
    descriptor: &ComponentDescriptor,
    arrays: &[Option<arrow::array::ArrayRef>],
) -> Result<SerializedComponentColumn, arrow::error::ArrowError> {
    use arrow::array::{Array as _, ListArray};
    use arrow::buffer::{NullBuffer, OffsetBuffer};
    use arrow::datatypes::Field;
    let present: Vec<&dyn arrow::array::Array> = arrays.iter().flatten().map(|a| a.as_ref()).collect();
    let values = concat(&present)?;
    let offsets = OffsetBuffer::from_lengths(arrays.iter().map(|a| a.as_ref().map_or(0, |a| a.len())));
    let nulls = arrays.iter().any(Option::is_none).then(|| NullBuffer::from_iter(arrays.iter().map(Option::is_some)));
    let field = Field::new_list_field(values.data_type().clone(), true);
    let list = ListArray::try_new(field.into(), offsets, values, nulls)?;
    Ok(SerializedComponentColumn::new(list, descriptor.clone()))
}

/// The frames' arrays of one component end to end. The scene's are mostly flat numbers
/// (radii, colours) and 3-vectors of them (positions, vectors): those are copied value by
/// value instead of through Arrow's general `concat` and its per-array bookkeeping, which a
/// profile of `veer bench bridge` showed as the largest part of sending a batch of frames;
/// any other type, or one with nulls, goes to `concat`. (Sliced inputs are fine: a sliced
/// `FixedSizeListArray`'s `values()` is sliced too.)
fn concat(arrays: &[&dyn arrow::array::Array]) -> Result<arrow::array::ArrayRef, arrow::error::ArrowError> {
    use arrow::array::{AsArray as _, FixedSizeListArray};
    use arrow::datatypes::{DataType, Float32Type, UInt32Type};
    use std::sync::Arc;
    let Some(first) = arrays.first() else { return arrow::compute::concat(arrays) };
    let dt = first.data_type();
    if arrays.iter().any(|a| a.data_type() != dt || a.null_count() > 0) {
        return arrow::compute::concat(arrays);
    }
    match dt {
        DataType::Float32 => Ok(Arc::new(flat::<Float32Type>(arrays))),
        DataType::UInt32 => Ok(Arc::new(flat::<UInt32Type>(arrays))),
        DataType::FixedSizeList(field, size) if field.data_type() == &DataType::Float32 => {
            let values: Vec<&dyn arrow::array::Array> =
                arrays.iter().map(|a| a.as_fixed_size_list().values().as_ref()).collect();
            if values.iter().any(|v| v.null_count() > 0) {
                return arrow::compute::concat(arrays);
            }
            let values = Arc::new(flat::<Float32Type>(&values));
            Ok(Arc::new(FixedSizeListArray::try_new(field.clone(), *size, values, None)?))
        }
        _ => arrow::compute::concat(arrays),
    }
}

/// Primitive arrays of type `T` (without nulls) end to end.
fn flat<T: arrow::datatypes::ArrowPrimitiveType>(
    arrays: &[&dyn arrow::array::Array],
) -> arrow::array::PrimitiveArray<T> {
    use arrow::array::AsArray as _;
    let mut out = Vec::with_capacity(arrays.iter().map(|a| a.len()).sum());
    for a in arrays {
        out.extend_from_slice(a.as_primitive::<T>().values());
    }
    arrow::array::PrimitiveArray::<T>::new(out.into(), None)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fast_concatenation_equals_arrows() {
        use rerun::external::arrow::array::Array as _;
        // Each kind the scene has: 3-vectors, colours, radii, labels (Arrow's path).
        let frames = [
            rerun::Points3D::new([[0.0, 1.0, 2.0], [3.0, 4.0, 5.0]])
                .with_radii([0.1, 0.2])
                .with_colors([rerun::Color::from_rgb(1, 2, 3)])
                .with_labels(["a"]),
            rerun::Points3D::new([[6.0, 7.0, 8.0]])
                .with_radii([0.3])
                .with_colors([rerun::Color::from_rgb(4, 5, 6)])
                .with_labels(["b"]),
        ];
        let batches: Vec<Vec<rerun::SerializedComponentBatch>> =
            frames.iter().map(|f| f.as_serialized_batches()).collect();
        for b in &batches[0] {
            let arrays: Vec<&dyn arrow::array::Array> = batches
                .iter()
                .map(|bs| bs.iter().find(|x| x.descriptor == b.descriptor).unwrap().array.as_ref())
                .collect();
            let fast = concat(&arrays).unwrap();
            let arrow = arrow::compute::concat(&arrays).unwrap();
            assert_eq!(fast.to_data(), arrow.to_data(), "{}", b.descriptor);
            assert_eq!(fast.len(), arrays.iter().map(|a| a.len()).sum::<usize>());
        }
    }

    #[test]
    fn rows_of_the_wrong_width_are_refused_and_the_period_closes_a_batch() {
        let mut b = ScalarRows::new(50);
        let q = b.series("plots/a/q", 3);
        assert_eq!(b.series("plots/a/q", 3), q, "registered once");
        let e = b.push(q, 0, [1.0, 2.0].into_iter()).unwrap_err().to_string();
        assert!(e.contains("plots/a/q") && e.contains("2 values") && e.contains("has 3"), "{e}");
        assert!(!b.due(10), "nothing buffered");
        b.push(q, 10, [1.0, 2.0, 3.0].into_iter()).unwrap();
        assert!(!b.due(59));
        // 50 ns of wall-clock time have passed by now (made sure: a fast machine runs the
        // lines above in less).
        std::thread::sleep(std::time::Duration::from_micros(1));
        assert!(b.due(60), "a period after the first row");
        assert!(b.due(5), "time went back");
    }

    #[test]
    fn a_batch_waits_for_a_period_of_wall_clock_time_too() {
        let mut b = ScalarRows::new(200_000_000);
        let id = b.series("x", 1);
        b.push1(id, 0, 1.0).unwrap();
        assert!(!b.due(10_000_000_000), "10 s of stamps at once, faster than real time: not yet");
        std::thread::sleep(Duration::from_millis(210));
        assert!(b.due(200_000_000));
        assert!(!b.due(100_000_000), "a period of wall time, but not of stamps");
    }

    #[test]
    fn frames_make_one_list_entry_per_frame_with_nulls_where_a_component_was_missing() {
        let mut f = Frames::default();
        f.log("world/p", 1, &rerun::Points3D::new([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]).with_radii([0.1]));
        f.log("world/p", 2, &rerun::Points3D::new([[2.0, 0.0, 0.0]]));
        assert_eq!(f.rows(), 2);
        let e = &f.entities[0];
        let (_, radii) = e.components.iter().find(|(d, _)| d.component.as_str().contains("radii")).unwrap();
        let mut radii = radii.clone();
        radii.resize(2, None);
        let col = column(&e.components[0].0, &radii).unwrap();
        use rerun::external::arrow::array::Array as _;
        assert_eq!(col.list_array.len(), 2, "two frames");
        assert!(col.list_array.is_valid(0) && col.list_array.is_null(1), "radii in the first frame only");
    }
}
