//! Writing a recording: [`McapRecorder`], in chunks closed on a time and a size bound
//! ([`WriteOptions`]) so that a recorder killed at any moment leaves every closed chunk
//! readable (`crate::scan`).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use protocol::{CameraImage, Message, SCHEMA_VERSION, foxglove};

use crate::{MESSAGE_ENCODING, RecordingError, SCHEMA_ENCODING, VERSION_KEY};

/// How a recording is cut into chunks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WriteOptions {
    /// A chunk is closed once it holds messages received this long apart (s; default 1): a
    /// recorder killed loses at most this much. Also closed by [`McapRecorder::tick`] when
    /// no message comes.
    pub chunk_period_s: f64,
    /// A chunk is closed once it holds this many bytes (uncompressed; default 1 MiB).
    pub chunk_size_bytes: u64,
    /// Sync each closed chunk to the disk (`fdatasync`; default true), so a power cut loses
    /// no more than a killed process does.
    pub sync: bool,
}

impl Default for WriteOptions {
    fn default() -> Self {
        Self { chunk_period_s: 1.0, chunk_size_bytes: 1 << 20, sync: true }
    }
}

/// Writes a recording.
pub struct McapRecorder {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    /// The same file, for syncing closed chunks.
    file: File,
    options: WriteOptions,
    schemas: BTreeMap<&'static str, u16>,
    channels: BTreeMap<String, u16>,
    sequence: u32,
    /// Log time of the open chunk's first message.
    chunk_start_ns: Option<u64>,
    chunks: u64,
    messages: u64,
}

impl McapRecorder {
    /// A new recording at `path` (replaced if it exists), with the default [`WriteOptions`].
    pub fn create(path: &Path) -> Result<Self, RecordingError> {
        Self::create_with(path, WriteOptions::default())
    }

    /// A new recording at `path` (replaced if it exists).
    pub fn create_with(path: &Path, options: WriteOptions) -> Result<Self, RecordingError> {
        let io = |source| RecordingError::Io { path: path.to_path_buf(), source };
        if !(options.chunk_period_s.is_finite() && options.chunk_period_s > 0.0) {
            return Err(RecordingError::Mcap {
                path: path.to_path_buf(),
                reason: format!("chunk period {} s must be a positive number", options.chunk_period_s),
            });
        }
        let file = File::create(path).map_err(io)?;
        let sync = file.try_clone().map_err(io)?;
        let writer = mcap::WriteOptions::new()
            .profile("veer")
            .library(concat!("veer ", env!("CARGO_PKG_VERSION")))
            .compression(Some(mcap::Compression::Lz4))
            .chunk_size(Some(options.chunk_size_bytes.max(1)))
            .create(BufWriter::new(file))
            .map_err(|e| RecordingError::Mcap { path: path.to_path_buf(), reason: e.to_string() })?;
        Ok(Self {
            path: path.to_path_buf(),
            writer,
            file: sync,
            options,
            schemas: BTreeMap::new(),
            channels: BTreeMap::new(),
            sequence: 0,
            chunk_start_ns: None,
            chunks: 0,
            messages: 0,
        })
    }

    fn mcap_err(&self, e: mcap::McapError) -> RecordingError {
        RecordingError::Mcap { path: self.path.clone(), reason: e.to_string() }
    }

    /// Write a message of `type_name` received on `key` at `log_time_ns`, stamped `stamp_ns`.
    /// The open chunk is closed first when it already spans the chunk period.
    pub fn write(
        &mut self,
        key: &str,
        type_name: &'static str,
        log_time_ns: u64,
        stamp_ns: u64,
        bytes: &[u8],
    ) -> Result<(), RecordingError> {
        self.tick(log_time_ns)?;
        if type_name == CameraImage::TYPE_NAME {
            // A camera frame in Foxglove's schema (the recorder got it validated).
            let img: CameraImage = protocol::decode(bytes).map_err(|e| RecordingError::Message {
                path: self.path.clone(),
                index: self.sequence as usize,
                topic: key.to_string(),
                reason: e.to_string(),
            })?;
            let (schema, pb) = foxglove::encode_image(&img);
            let channel = self.channel(key, schema)?;
            return self.put(channel, log_time_ns, stamp_ns, &pb);
        }
        let channel = self.channel(key, type_name)?;
        self.put(channel, log_time_ns, stamp_ns, bytes)
    }

    /// Close the open chunk if its first message was received a chunk period or more before
    /// `now_ns` (ns since the Unix epoch, the log times' clock). Call it when no message
    /// comes, so a quiet cell's last messages are not left in an open chunk.
    pub fn tick(&mut self, now_ns: u64) -> Result<(), RecordingError> {
        let period_ns = (self.options.chunk_period_s * 1e9) as u64;
        if self.chunk_start_ns.is_some_and(|t0| now_ns.saturating_sub(t0) >= period_ns) {
            self.close_chunk()?;
        }
        Ok(())
    }

    /// Close the open chunk now (if there is one): hand it to the kernel and, with
    /// [`WriteOptions::sync`], to the disk.
    pub fn close_chunk(&mut self) -> Result<(), RecordingError> {
        if self.chunk_start_ns.take().is_none() {
            return Ok(());
        }
        self.writer.flush().map_err(|e| self.mcap_err(e))?;
        self.chunks += 1;
        if self.options.sync {
            self.file.sync_data().map_err(|source| RecordingError::Io { path: self.path.clone(), source })?;
        }
        Ok(())
    }

    /// The channel of `key` with messages of `schema` (a veer type or a Foxglove schema).
    fn channel(&mut self, key: &str, schema: &'static str) -> Result<u16, RecordingError> {
        let id = format!("{key}\0{schema}");
        if let Some(&c) = self.channels.get(&id) {
            return Ok(c);
        }
        let fox = foxglove::descriptor_set(schema);
        let schema_id = match self.schemas.get(schema) {
            Some(&s) => s,
            None => {
                let s = match &fox {
                    Some(set) => self.writer.add_schema(schema, foxglove::ENCODING, set),
                    None => {
                        let data = format!(
                            "{schema}, schema version {SCHEMA_VERSION}: the postcard encoding of veer's protocol type (protocol/src/messages.rs)"
                        );
                        self.writer.add_schema(schema, SCHEMA_ENCODING, data.as_bytes())
                    }
                }
                .map_err(|e| self.mcap_err(e))?;
                self.schemas.insert(schema, s);
                s
            }
        };
        let (encoding, meta) = match fox {
            Some(_) => (foxglove::ENCODING, BTreeMap::new()),
            None => (MESSAGE_ENCODING, BTreeMap::from([(VERSION_KEY.to_string(), SCHEMA_VERSION.to_string())])),
        };
        let c = self.writer.add_channel(schema_id, key, encoding, &meta).map_err(|e| self.mcap_err(e))?;
        self.channels.insert(id, c);
        Ok(c)
    }

    fn put(&mut self, channel: u16, log_time_ns: u64, stamp_ns: u64, bytes: &[u8]) -> Result<(), RecordingError> {
        self.sequence = self.sequence.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: self.sequence,
            log_time: log_time_ns,
            publish_time: stamp_ns,
        };
        self.writer.write_to_known_channel(&header, bytes).map_err(|e| self.mcap_err(e))?;
        self.chunk_start_ns.get_or_insert(log_time_ns);
        self.messages += 1;
        Ok(())
    }

    /// Messages written so far.
    pub fn messages(&self) -> u64 {
        self.messages
    }

    /// Chunks closed so far by the time bound, [`Self::tick`] or [`Self::close_chunk`] (the
    /// size bound's closings are the MCAP writer's and not counted).
    pub fn chunks_closed(&self) -> u64 {
        self.chunks
    }

    /// Close the file (its summary and end magic).
    pub fn finish(mut self) -> Result<(), RecordingError> {
        self.writer.finish().map_err(|e| RecordingError::Mcap { path: self.path.clone(), reason: e.to_string() })?;
        // `finish` flushed the summary into the buffered writer; hand it to the kernel.
        let mut w = self.writer.into_inner();
        std::io::Write::flush(&mut w).map_err(|source| RecordingError::Io { path: self.path.clone(), source })?;
        if self.options.sync {
            self.file.sync_data().map_err(|source| RecordingError::Io { path: self.path, source })?;
        }
        Ok(())
    }
}
