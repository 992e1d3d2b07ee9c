//! MCAP's records, parsed with every length checked against the bytes that hold it.
//!
//! The layout is the MCAP specification's (<https://mcap.dev/spec>): after the magic, records
//! of an opcode (u8), a length (u64 LE) and a body; chunks hold records of the same form,
//! compressed. Only what a reader of messages needs is parsed — Schema (0x03), Channel
//! (0x04), Message (0x05), Chunk (0x06), and Data End (0x0F) / Footer (0x02) where the data
//! section stops; every other record is stepped over by its length.
//!
//! Why the project has its own: the `mcap` crate's reader (0.25) reserves what a record's
//! length or a string's length says before it checks that the bytes are there, so a damaged
//! or hostile file of a few hundred bytes made it ask for 2⁵⁸ bytes and abort the process
//! (found by `tests/fuzz.rs`). Here no length is trusted: a string, a record or a chunk that
//! claims more than its enclosing bytes is damage, reported with where it is; a chunk is
//! decompressed only up to the size its header claims, only if its codec could give that much
//! from its compressed bytes (LZ4: 255 × them, Zstandard: 32 768 ×), and only while all the
//! chunks of the file claim at most 1024 × its bytes + 64 MiB; its CRC is checked when the
//! writer wrote one. Names kept (topics, schema names, encodings) are at most 1024 bytes.
//! Memory is therefore bounded by a multiple of the input, whatever the input.

use std::collections::HashMap;
use std::io::Read;
use std::sync::Arc;

use crate::VERSION_KEY;

/// MCAP's magic, at the start and at the end of a file.
pub const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

const FOOTER: u8 = 0x02;
const SCHEMA: u8 = 0x03;
const CHANNEL: u8 = 0x04;
const MESSAGE: u8 = 0x05;
const CHUNK: u8 = 0x06;
const DATA_END: u8 = 0x0F;

/// The footer's body: summary start, summary offset start (u64 each), summary CRC (u32).
const FOOTER_BODY: usize = 20;
/// A record's opcode and length.
const RECORD_HEAD: usize = 9;

/// How much a chunk may claim uncompressed, as (ratio, slack): at most `ratio × its
/// compressed bytes + slack`, what the format can give at all. LZ4 expands a byte into at most
/// 255; Zstandard's densest block (4 bytes of run-length for 128 KiB) into 32 768. A chunk
/// claiming more is damaged.
const LZ4_MOST: (u64, u64) = (255, 64);
const ZSTD_MOST: (u64, u64) = (32_768, 1024);
/// What all the chunks of a file may claim together, as (ratio, slack): 1024 × the file's
/// bytes + 64 MiB. The decompressed messages are kept, so this bounds what a file can make the
/// reader hold — a legitimate file stays far below it (veer's LZ4 recordings ~3 ×; a black
/// camera frame of 6 MB in a few hundred bytes of Zstandard is inside the slack).
const FILE_MOST: (u64, u64) = (1024, 64 << 20);
/// The longest topic, schema name, message encoding or schema version read (bytes): each
/// channel keeps them and each message of veer's its topic, so their length is bounded too.
const MAX_NAME: u64 = 1024;
/// The largest Zstandard window read: 2²³ bytes.
const ZSTD_WINDOW_LOG_MAX: u32 = 23;

/// A channel of a recording.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Channel {
    /// Its topic (for veer's recordings, the key expression).
    pub topic: String,
    /// Its schema's name (`""` without a schema).
    pub schema: String,
    /// Its message encoding.
    pub message_encoding: String,
    /// The `schema_version` of its metadata, if any.
    pub schema_version: Option<String>,
}

/// A message as stored, with its channel.
#[derive(Debug, Clone, PartialEq)]
pub struct Raw {
    /// Its channel (shared by the channel's messages).
    pub channel: Arc<Channel>,
    /// Log time (ns).
    pub log_time_ns: u64,
    /// Publish time (ns).
    pub publish_time_ns: u64,
    /// The bytes.
    pub data: Vec<u8>,
}

/// What a walk over a file's data section found.
pub(crate) struct Walk {
    /// The messages, in file order.
    pub messages: Vec<Raw>,
    /// Where and why the walk stopped before the end of the data section (`None`: it reached
    /// Data End or the footer).
    pub stopped: Option<String>,
}

/// Whether `buf` ends as a complete MCAP file does: a footer record, then the magic.
pub(crate) fn has_footer(buf: &[u8]) -> Result<(), String> {
    let tail = RECORD_HEAD + FOOTER_BODY + MAGIC.len();
    if buf.len() < MAGIC.len() + tail {
        return Err(format!("{} bytes, too short for a footer and the end magic", buf.len()));
    }
    if !buf.ends_with(MAGIC) {
        return Err("no end magic".into());
    }
    let at = buf.len() - tail;
    let len = Fields::new(&buf[at + 1..at + RECORD_HEAD]).u64("record length")?;
    if buf[at] != FOOTER || len != FOOTER_BODY as u64 {
        return Err(format!(
            "no footer record before the end magic (byte {at}: opcode {:#04x}, length {len})",
            buf[at]
        ));
    }
    Ok(())
}

/// Walk the records of `buf` (which starts with the magic) up to Data End, the footer, the
/// end of the bytes, or the first damaged record.
pub(crate) fn walk(buf: &[u8]) -> Walk {
    let mut state = State {
        budget: (buf.len() as u64).saturating_mul(FILE_MOST.0).saturating_add(FILE_MOST.1),
        ..State::default()
    };
    let stopped = match state.records(buf, MAGIC.len(), None) {
        Ok(Stop::DataEnd) => None,
        Ok(Stop::EndOfBytes) => Some(format!("the data ends after byte {} without its Data End record", buf.len())),
        Err(reason) => Some(reason),
    };
    Walk { messages: state.messages, stopped }
}

enum Stop {
    DataEnd,
    EndOfBytes,
}

#[derive(Default)]
struct State {
    /// Schema names by id.
    schemas: HashMap<u16, String>,
    channels: HashMap<u16, Arc<Channel>>,
    messages: Vec<Raw>,
    /// Uncompressed bytes the rest of the file's chunks may still claim ([`FILE_MOST`]).
    budget: u64,
}

impl State {
    /// The records of `buf` from `at`; `chunk` is the offset of the chunk they are inside
    /// (for the messages of damage), `None` at the top level.
    fn records(&mut self, buf: &[u8], mut at: usize, chunk: Option<usize>) -> Result<Stop, String> {
        let place = |at: usize| match chunk {
            None => format!("byte {at}"),
            Some(c) => format!("byte {at} inside the chunk at byte {c}"),
        };
        while at < buf.len() {
            let left = buf.len() - at;
            if left < RECORD_HEAD {
                return Err(format!("a record cut short at {}: {left} of its {RECORD_HEAD} header bytes", place(at)));
            }
            let op = buf[at];
            let len = Fields::new(&buf[at + 1..at + RECORD_HEAD]).u64("record length")?;
            let body_at = at + RECORD_HEAD;
            let room = (buf.len() - body_at) as u64;
            if len > room {
                return Err(format!(
                    "the record at {} (opcode {op:#04x}) claims {len} bytes, {room} are left{}",
                    place(at),
                    if chunk.is_none() { " (the file is cut short there)" } else { "" }
                ));
            }
            // len ≤ room, which is a usize.
            let body = &buf[body_at..body_at + len as usize];
            let damaged = |what: String| format!("the record at {} (opcode {op:#04x}): {what}", place(at));
            match op {
                SCHEMA => self.schema(body).map_err(damaged)?,
                CHANNEL => self.channel(body).map_err(damaged)?,
                MESSAGE => self.message(body).map_err(damaged)?,
                CHUNK if chunk.is_none() => {
                    let records = decompress(body, &mut self.budget).map_err(damaged)?;
                    match self.records(&records, 0, Some(at))? {
                        Stop::EndOfBytes => {}
                        Stop::DataEnd => return Err(damaged("a Data End record inside a chunk".into())),
                    }
                }
                CHUNK => return Err(damaged("a chunk inside a chunk".into())),
                DATA_END | FOOTER if chunk.is_none() => return Ok(Stop::DataEnd),
                DATA_END | FOOTER => return Err(damaged("the end of the data inside a chunk".into())),
                _ => {}
            }
            at = body_at + len as usize;
        }
        Ok(Stop::EndOfBytes)
    }

    fn schema(&mut self, body: &[u8]) -> Result<(), String> {
        let mut c = Fields::new(body);
        let id = c.u16("id")?;
        let name = c.name("name")?;
        let _encoding = c.bytes_u32("encoding")?;
        let _data = c.bytes_u32("data")?;
        // Id 0 is invalid, "should be ignored by readers" (the specification).
        if id != 0 {
            self.schemas.entry(id).or_insert(name);
        }
        Ok(())
    }

    fn channel(&mut self, body: &[u8]) -> Result<(), String> {
        let mut c = Fields::new(body);
        let id = c.u16("id")?;
        let schema_id = c.u16("schema id")?;
        let topic = c.name("topic")?;
        let message_encoding = c.name("message encoding")?;
        let map = c.bytes_u32("metadata")?;
        let mut m = Fields::new(map);
        let mut schema_version = None;
        while !m.rest().is_empty() {
            let key = m.bytes_u32("metadata key")?;
            if key == VERSION_KEY.as_bytes() {
                schema_version = Some(m.name("schema version")?);
            } else {
                let _value = m.bytes_u32("metadata value")?;
            }
        }
        if self.channels.contains_key(&id) {
            return Ok(());
        }
        let schema = match schema_id {
            0 => String::new(),
            s => self
                .schemas
                .get(&s)
                .cloned()
                .ok_or_else(|| format!("channel {id} names schema {s}, not defined before it"))?,
        };
        self.channels.insert(id, Arc::new(Channel { topic, schema, message_encoding, schema_version }));
        Ok(())
    }

    fn message(&mut self, body: &[u8]) -> Result<(), String> {
        let mut c = Fields::new(body);
        let channel_id = c.u16("channel id")?;
        let _sequence = c.u32("sequence")?;
        let log_time_ns = c.u64("log time")?;
        let publish_time_ns = c.u64("publish time")?;
        let channel = self
            .channels
            .get(&channel_id)
            .ok_or_else(|| format!("a message on channel {channel_id}, not defined before it"))?
            .clone();
        self.messages.push(Raw { channel, log_time_ns, publish_time_ns, data: c.rest().to_vec() });
        Ok(())
    }
}

/// A chunk's records, decompressed and checked against its header.
fn decompress(body: &[u8], budget: &mut u64) -> Result<Vec<u8>, String> {
    let mut c = Fields::new(body);
    let _start = c.u64("message start time")?;
    let _end = c.u64("message end time")?;
    let size = c.u64("uncompressed size")?;
    let crc = c.u32("uncompressed CRC")?;
    let compression = c.name("compression")?;
    let records = c.bytes_u64("records")?;
    let compressed = records.len() as u64;
    let out = match compression.as_str() {
        "" => {
            if size != compressed {
                return Err(format!("an uncompressed chunk of {compressed} bytes claims {size}"));
            }
            spend(budget, size)?;
            records.to_vec()
        }
        "lz4" | "zstd" => {
            let (ratio, slack) = if compression == "lz4" { LZ4_MOST } else { ZSTD_MOST };
            if size > compressed.saturating_mul(ratio).saturating_add(slack) {
                return Err(format!(
                    "the chunk claims {size} bytes uncompressed from {compressed}: more than {ratio} × them + {slack} ({compression})"
                ));
            }
            spend(budget, size)?;
            let size =
                usize::try_from(size).map_err(|_| format!("a chunk of {size} bytes does not fit this machine"))?;
            let codec = |e: std::io::Error| format!("{compression}: {e}");
            if compression == "lz4" {
                read_exactly(lz4::Decoder::new(records).map_err(codec)?, size, &compression)?
            } else {
                let mut z = zstd::stream::read::Decoder::with_buffer(records).map_err(codec)?;
                // The window the decoder allocates (in C, outside Rust's allocator) is what the
                // frame asks for: at most 8 MiB here (zstd's levels use up to that for inputs
                // of a chunk's size; a frame asking more is refused by the decoder).
                z.window_log_max(ZSTD_WINDOW_LOG_MAX).map_err(codec)?;
                read_exactly(z, size, &compression)?
            }
        }
        other => {
            return Err(format!(
                "a chunk compressed with {other:?}: this reader reads lz4, zstd and uncompressed chunks"
            ));
        }
    };
    if crc != 0 {
        let got = crc32fast::hash(&out);
        if got != crc {
            return Err(format!("the chunk's CRC is {got:#010x}, its header says {crc:#010x}"));
        }
    }
    Ok(out)
}

/// Take a chunk's `size` from what the file's chunks may still claim ([`FILE_MOST`]).
fn spend(budget: &mut u64, size: u64) -> Result<(), String> {
    if size > *budget {
        return Err(format!(
            "the chunk claims {size} bytes uncompressed, more than the file's chunks may claim in all \
             ({} × its bytes + {} MiB; {} left)",
            FILE_MOST.0,
            FILE_MOST.1 >> 20,
            *budget
        ));
    }
    *budget -= size;
    Ok(())
}

/// Exactly `size` bytes from the decompressor `r` (a stream that gives fewer or more is
/// damaged), read in pieces so that a stream that stops early costs what it gave.
fn read_exactly(mut r: impl Read, size: usize, codec: &str) -> Result<Vec<u8>, String> {
    // Room for what a real chunk usually gives; a header's claim costs nothing until the
    // bytes come.
    let mut out = Vec::with_capacity(size.min(1 << 20));
    // One byte more than claimed tells a chunk that holds more than its header says.
    let mut piece = [0u8; 16 * 1024];
    while out.len() <= size {
        let n = r.read(&mut piece).map_err(|e| format!("{codec} after {} bytes: {e}", out.len()))?;
        if n == 0 {
            break;
        }
        out.extend_from_slice(&piece[..n.min(size + 1 - out.len())]);
    }
    if out.len() != size {
        return Err(format!(
            "the chunk decompresses to {}{} bytes, its header claims {size}",
            if out.len() > size { "more than " } else { "" },
            out.len().min(size)
        ));
    }
    Ok(out)
}

/// The fields of a record's body, each read only if its bytes are there.
struct Fields<'a> {
    b: &'a [u8],
    at: usize,
}

impl<'a> Fields<'a> {
    fn new(b: &'a [u8]) -> Self {
        Fields { b, at: 0 }
    }

    fn rest(&self) -> &'a [u8] {
        &self.b[self.at..]
    }

    fn take(&mut self, n: u64, what: &str) -> Result<&'a [u8], String> {
        let left = (self.b.len() - self.at) as u64;
        if n > left {
            return Err(format!("its {what} needs {n} bytes, {left} are left in the record"));
        }
        let s = &self.b[self.at..self.at + n as usize];
        self.at += n as usize;
        Ok(s)
    }

    /// The next `N` bytes as an array (for the little-endian integers).
    fn array<const N: usize>(&mut self, what: &str) -> Result<[u8; N], String> {
        let mut a = [0u8; N];
        a.copy_from_slice(self.take(N as u64, what)?);
        Ok(a)
    }

    fn u16(&mut self, what: &str) -> Result<u16, String> {
        self.array(what).map(u16::from_le_bytes)
    }

    fn u32(&mut self, what: &str) -> Result<u32, String> {
        self.array(what).map(u32::from_le_bytes)
    }

    fn u64(&mut self, what: &str) -> Result<u64, String> {
        self.array(what).map(u64::from_le_bytes)
    }

    fn bytes_u32(&mut self, what: &str) -> Result<&'a [u8], String> {
        let n = self.u32(what)?;
        self.take(u64::from(n), what)
    }

    fn bytes_u64(&mut self, what: &str) -> Result<&'a [u8], String> {
        let n = self.u64(what)?;
        self.take(n, what)
    }

    /// A string kept by the reader: UTF-8, at most [`MAX_NAME`] bytes.
    fn name(&mut self, what: &str) -> Result<String, String> {
        let b = self.bytes_u32(what)?;
        if b.len() as u64 > MAX_NAME {
            return Err(format!("its {what} is {} bytes long, this reader takes at most {MAX_NAME}", b.len()));
        }
        String::from_utf8(b.to_vec()).map_err(|_| format!("its {what} is not UTF-8"))
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    fn record(op: u8, body: &[u8]) -> Vec<u8> {
        let mut r = vec![op];
        r.extend_from_slice(&(body.len() as u64).to_le_bytes());
        r.extend_from_slice(body);
        r
    }

    fn string(s: &str) -> Vec<u8> {
        let mut b = (s.len() as u32).to_le_bytes().to_vec();
        b.extend_from_slice(s.as_bytes());
        b
    }

    fn file(records: &[Vec<u8>]) -> Vec<u8> {
        let mut f = MAGIC.to_vec();
        for r in records {
            f.extend_from_slice(r);
        }
        f
    }

    fn channel(id: u16, schema: u16) -> Vec<u8> {
        let mut b = id.to_le_bytes().to_vec();
        b.extend_from_slice(&schema.to_le_bytes());
        b.extend(string("veer/x"));
        b.extend(string("postcard"));
        b.extend_from_slice(&0u32.to_le_bytes());
        record(CHANNEL, &b)
    }

    fn message(channel: u16, data: &[u8]) -> Vec<u8> {
        let mut b = channel.to_le_bytes().to_vec();
        b.extend_from_slice(&[0; 4 + 8 + 8]);
        b.extend_from_slice(data);
        record(MESSAGE, &b)
    }

    #[test]
    fn messages_outside_chunks_are_read_up_to_data_end() {
        let f = file(&[channel(1, 0), message(1, b"abc"), message(1, b"d"), record(DATA_END, &[0; 4])]);
        let w = walk(&f);
        assert!(w.stopped.is_none(), "{:?}", w.stopped);
        assert_eq!(w.messages.len(), 2);
        assert_eq!(w.messages[0].data, b"abc");
        assert_eq!(w.messages[0].channel.topic, "veer/x");
    }

    #[test]
    fn a_string_claiming_four_gigabytes_is_damage_not_an_allocation() {
        let mut body = 1u16.to_le_bytes().to_vec();
        body.extend_from_slice(&0u16.to_le_bytes());
        body.extend_from_slice(&u32::MAX.to_le_bytes());
        let f = file(&[record(CHANNEL, &body)]);
        let w = walk(&f);
        let why = w.stopped.unwrap();
        assert!(why.contains("topic needs 4294967295 bytes, 0 are left"), "{why}");
    }

    #[test]
    fn a_record_claiming_more_than_the_file_is_where_the_file_is_cut() {
        let mut f = file(&[channel(1, 0), message(1, b"abc")]);
        f.extend(record(MESSAGE, &[0; 30])[..9].iter().copied().chain([1, 0]));
        let w = walk(&f);
        assert_eq!(w.messages.len(), 1);
        let why = w.stopped.unwrap();
        assert!(why.contains("claims 30 bytes, 2 are left (the file is cut short there)"), "{why}");
    }

    #[test]
    fn a_message_before_its_channel_and_a_channel_before_its_schema_are_refused() {
        let w = walk(&file(&[message(7, b"x")]));
        assert!(w.stopped.unwrap().contains("channel 7, not defined before it"));
        let w = walk(&file(&[channel(1, 3)]));
        assert!(w.stopped.unwrap().contains("names schema 3, not defined before it"));
    }

    #[test]
    fn schema_zero_is_ignored_and_long_names_are_refused() {
        let mut schema0 = 0u16.to_le_bytes().to_vec();
        schema0.extend(string("x"));
        schema0.extend(string("y"));
        schema0.extend_from_slice(&0u32.to_le_bytes());
        let w = walk(&file(&[record(SCHEMA, &schema0), channel(1, 0), message(1, b"m"), record(DATA_END, &[0; 4])]));
        assert!(w.stopped.is_none(), "{:?}", w.stopped);
        assert_eq!(w.messages.len(), 1);
        // A topic of 1025 bytes: each message of a channel keeps its topic, so it is bounded.
        let mut long = 1u16.to_le_bytes().to_vec();
        long.extend_from_slice(&0u16.to_le_bytes());
        long.extend(string(&"t".repeat(1025)));
        let why = walk(&file(&[record(CHANNEL, &long)])).stopped.unwrap();
        assert!(why.contains("its topic is 1025 bytes long, this reader takes at most 1024"), "{why}");
        // A channel defined twice keeps its first definition.
        let w = walk(&file(&[channel(1, 0), channel(1, 0), message(1, b"m"), record(DATA_END, &[0; 4])]));
        assert_eq!(w.messages.len(), 1);
    }

    fn chunk(compression: &str, size: u64, crc: u32, records: &[u8]) -> Vec<u8> {
        let mut b = [0u8; 16].to_vec();
        b.extend_from_slice(&size.to_le_bytes());
        b.extend_from_slice(&crc.to_le_bytes());
        b.extend(string(compression));
        b.extend_from_slice(&(records.len() as u64).to_le_bytes());
        b.extend_from_slice(records);
        record(CHUNK, &b)
    }

    #[test]
    fn chunks_are_checked_against_their_size_and_crc() {
        let inner = [channel(1, 0), message(1, b"hello")].concat();
        let crc = crc32fast::hash(&inner);
        let n = inner.len() as u64;
        let w = walk(&file(&[chunk("", n, crc, &inner), record(DATA_END, &[0; 4])]));
        assert!(w.stopped.is_none(), "{:?}", w.stopped);
        assert_eq!(w.messages.len(), 1);
        let w = walk(&file(&[chunk("", n, crc ^ 1, &inner)]));
        assert!(w.stopped.unwrap().contains("CRC"));
        let w = walk(&file(&[chunk("", n + 1, 0, &inner)]));
        assert!(w.stopped.unwrap().contains("claims"));
        // LZ4: a header that claims more than 255 × the compressed bytes is not decompressed.
        let w = walk(&file(&[chunk("lz4", 1 << 58, 0, &inner)]));
        let why = w.stopped.unwrap();
        assert!(why.contains("more than 255 × them + 64 (lz4)"), "{why}");
        let w = walk(&file(&[chunk("zstd", 1 << 40, 0, &inner)]));
        let why = w.stopped.unwrap();
        assert!(why.contains("more than 32768 × them + 1024 (zstd)"), "{why}");
        // Within the format's ratio but beyond the file's budget (1024 × the file + 64 MiB).
        let w = walk(&file(&[chunk("zstd", 80 << 20, 0, &vec![0; 4096])]));
        let why = w.stopped.unwrap();
        assert!(why.contains("more than the file's chunks may claim in all"), "{why}");
        let w = walk(&file(&[chunk("brotli", n, 0, &inner)]));
        assert!(w.stopped.unwrap().contains("\"brotli\""));
    }

    #[test]
    fn compressed_chunks_give_exactly_their_claimed_size() {
        let inner = [channel(1, 0), message(1, b"hello")].concat();
        let mut enc = lz4::EncoderBuilder::new().build(Vec::new()).unwrap();
        std::io::Write::write_all(&mut enc, &inner).unwrap();
        let (lz, r) = enc.finish();
        r.unwrap();
        let zs = zstd::encode_all(&inner[..], 3).unwrap();
        let n = inner.len() as u64;
        for (codec, bytes) in [("lz4", lz), ("zstd", zs)] {
            let w = walk(&file(&[chunk(codec, n, crc32fast::hash(&inner), &bytes), record(DATA_END, &[0; 4])]));
            assert!(w.stopped.is_none(), "{codec}: {:?}", w.stopped);
            assert_eq!(w.messages[0].data, b"hello");
            for claim in [n - 1, n + 1] {
                let w = walk(&file(&[chunk(codec, claim, 0, &bytes)]));
                let why = w.stopped.unwrap();
                assert!(why.contains(&format!("its header claims {claim}")), "{codec}: {why}");
            }
            // Cut inside the compressed bytes: damage, not a panic or a wait.
            let w = walk(&file(&[chunk(codec, n, 0, &bytes[..bytes.len() / 2])]));
            assert!(w.messages.is_empty() && w.stopped.is_some(), "{codec}");
        }
    }

    #[test]
    fn the_footer_is_found_only_at_the_end() {
        let mut f = file(&[record(DATA_END, &[0; 4]), record(FOOTER, &[0; FOOTER_BODY])]);
        assert!(has_footer(&f).is_err(), "no end magic yet");
        f.extend_from_slice(MAGIC);
        has_footer(&f).unwrap();
        assert!(has_footer(&f[..f.len() - 1]).is_err());
    }
}
