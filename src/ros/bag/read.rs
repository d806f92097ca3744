//! Streaming reads of a bag's storage files: each file yields its messages in time order, one
//! at a time, and [`BagMessages`] merges the files. Memory is a few messages and one MCAP chunk
//! per file, whatever the bag's length.
//!
//! - Indexed MCAP (a summary with chunk indexes, what `ros2 bag record`, rosbags and our writer
//!   produce): the mcap crate's sans-io `IndexedReader` in log-time order, chunks read from the
//!   file with `seek` + `read` as it asks for them. A file is read, not memory-mapped, so the
//!   page cache it goes through is not counted as the process's memory.
//! - MCAP without a summary (a recording that was cut short): scanned once at open for its
//!   channels and whether its messages are in time order, then read linearly. Out of order, it
//!   is read whole and sorted, as before streaming (a warning says so).
//! - sqlite3: `SELECT ... ORDER BY timestamp, id` on a thread that owns the connection (a
//!   statement borrows its connection, so it cannot live in the iterator), rows handed over a
//!   channel of two. rosbag2's `timestamp_idx` makes that order an index scan.
//! - File compression: each file is decompressed, streaming, to a temporary file at open, kept
//!   for every pass and removed with the bag.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender};
use std::sync::Arc;

use mcap::sans_io::{IndexedReadEvent, IndexedReader, LinearReadEvent, LinearReader, LinearReaderOptions};

use super::layout;
use super::{io_err, topic_index, BagCompression, BagError, BagMessage, BagTopic, OfferedQos, Storage};

/// One storage file of a bag, opened: where its bytes are and how its ids map to the bag's
/// topics.
#[derive(Debug)]
pub(super) struct BagFile {
    /// The file as the bag names it, for messages.
    path: PathBuf,
    /// Its decompressed copy, for file compression.
    decompressed: Option<TempFile>,
    format: Format,
    /// The bag's topic index of each MCAP channel id or sqlite topic id of this file.
    topic_of: BTreeMap<i64, usize>,
    /// MCAP channels without a schema, by id: their topic, for the error a message on one gives.
    untyped: BTreeMap<i64, String>,
}

#[derive(Debug)]
enum Format {
    McapIndexed(Box<mcap::Summary>),
    McapLinear { in_order: bool },
    Sqlite,
}

/// A message as a file holds it: the file's own topic id.
struct RawMessage {
    id: i64,
    timestamp: u64,
    payload: Vec<u8>,
}

impl BagFile {
    /// Opens `file` and adds its topics to `topics` (a topic seen in an earlier file keeps its
    /// index there).
    pub(super) fn open(
        file: &Path,
        storage: Storage,
        compression: BagCompression,
        topics: &mut Vec<BagTopic>,
    ) -> Result<BagFile, BagError> {
        let decompressed = match compression {
            BagCompression::File => Some(decompress(file, storage)?),
            _ => None,
        };
        let mut bag_file = BagFile {
            path: file.to_owned(),
            decompressed,
            format: Format::Sqlite,
            topic_of: BTreeMap::new(),
            untyped: BTreeMap::new(),
        };
        match storage {
            Storage::Mcap => bag_file.open_mcap(topics)?,
            Storage::Sqlite3 => bag_file.open_sqlite(topics)?,
        }
        Ok(bag_file)
    }

    /// Where the file's plain bytes are.
    fn readable(&self) -> &Path {
        self.decompressed.as_ref().map_or(&self.path, |t| &t.path)
    }

    fn mcap_err(&self) -> impl Fn(mcap::McapError) -> BagError + '_ {
        |source| BagError::Mcap {
            path: self.path.clone(),
            source,
        }
    }

    fn open_mcap(&mut self, topics: &mut Vec<BagTopic>) -> Result<(), BagError> {
        let path = self.readable().to_owned();
        let mut file = File::open(&path).map_err(io_err(&self.path))?;
        let summary = read_summary(&mut file).map_err(|e| e.at(&self.path))?;
        match summary {
            Some(summary) if !summary.chunk_indexes.is_empty() => {
                check_chunk_sizes(&summary).map_err(|e| e.at(&self.path))?;
                let mut channels: Vec<_> = summary.channels.values().collect();
                channels.sort_by_key(|c| c.id);
                for c in channels {
                    let schema = c.schema.as_ref().map(|s| s.name.clone());
                    self.add_channel(c.id, &c.topic, schema, &c.message_encoding, &c.metadata, topics)?;
                }
                self.format = Format::McapIndexed(Box::new(summary));
            }
            _ => {
                // The summary reader left the file anywhere near its end.
                file.seek(SeekFrom::Start(0)).map_err(io_err(&self.path))?;
                let in_order = self.scan_mcap(file, topics)?;
                if !in_order {
                    tracing::warn!(
                        "{}: MCAP without a summary and with messages out of time order: read whole into memory",
                        self.path.display()
                    );
                }
                self.format = Format::McapLinear { in_order };
            }
        }
        Ok(())
    }

    /// Reads an MCAP file without a summary once, for its channels (which precede their
    /// messages) and whether its messages are in time order.
    fn scan_mcap(&mut self, file: File, topics: &mut Vec<BagTopic>) -> Result<bool, BagError> {
        let mut schemas: BTreeMap<u16, String> = BTreeMap::new();
        let mut last = 0;
        let mut in_order = true;
        let mut reader = Linear::new(file);
        while let Some(record) = reader.next_record().map_err(|e| e.at(&self.path))? {
            match record {
                mcap::records::Record::Schema { header, .. } => {
                    schemas.insert(header.id, header.name);
                }
                mcap::records::Record::Channel(c) => {
                    let schema = schemas.get(&c.schema_id).cloned();
                    self.add_channel(c.id, &c.topic, schema, &c.message_encoding, &c.metadata, topics)?;
                }
                mcap::records::Record::Message { header, .. } => {
                    in_order &= header.log_time >= last;
                    last = last.max(header.log_time);
                }
                _ => {}
            }
        }
        Ok(in_order)
    }

    fn add_channel(
        &mut self,
        id: u16,
        topic: &str,
        schema: Option<String>,
        encoding: &str,
        metadata: &BTreeMap<String, String>,
        topics: &mut Vec<BagTopic>,
    ) -> Result<(), BagError> {
        let Some(ros_type) = schema else {
            self.untyped.insert(i64::from(id), topic.to_owned());
            return Ok(());
        };
        let qos_text = metadata.get("offered_qos_profiles").cloned().unwrap_or_default();
        let offered_qos =
            OfferedQos::parse_profiles(&serde_yaml::Value::String(qos_text)).map_err(|message| {
                BagError::Metadata {
                    path: self.path.clone(),
                    message: format!("channel {topic}: {message}"),
                }
            })?;
        let i = topic_index(
            topics,
            BagTopic {
                name: topic.to_owned(),
                ros_type,
                serialization_format: encoding.to_owned(),
                offered_qos,
            },
        );
        self.topic_of.insert(i64::from(id), i);
        Ok(())
    }

    fn open_sqlite(&mut self, topics: &mut Vec<BagTopic>) -> Result<(), BagError> {
        let db = open_db(self.readable()).map_err(sqlite_err(&self.path))?;
        for (id, topic) in sqlite_topics(&db).map_err(sqlite_err(&self.path))? {
            let qos = topic.offered_qos;
            let offered_qos =
                OfferedQos::parse_profiles(&serde_yaml::Value::String(qos)).map_err(|message| {
                    BagError::Metadata {
                        path: self.path.clone(),
                        message: format!("topic {}: {message}", topic.name),
                    }
                })?;
            let i = topic_index(
                topics,
                BagTopic {
                    name: topic.name,
                    ros_type: topic.ros_type,
                    serialization_format: topic.serialization_format,
                    offered_qos,
                },
            );
            self.topic_of.insert(id, i);
        }
        Ok(())
    }

    /// A new pass over the file's messages, in time order.
    fn stream(self: &Arc<Self>) -> Result<FileStream, BagError> {
        let open = || File::open(self.readable()).map_err(io_err(&self.path));
        Ok(match &self.format {
            Format::McapIndexed(summary) => FileStream::Indexed {
                file: open()?,
                reader: IndexedReader::new(summary).map_err(self.mcap_err())?,
                chunk: Vec::new(),
            },
            Format::McapLinear { in_order: true } => FileStream::Linear(Linear::new(open()?)),
            Format::McapLinear { in_order: false } => {
                let mut reader = Linear::new(open()?);
                let mut all = Vec::new();
                while let Some(m) = reader.next_message().map_err(|e| e.at(&self.path))? {
                    all.push(m);
                }
                all.sort_by_key(|m| m.timestamp);
                FileStream::Sorted(all.into_iter())
            }
            Format::Sqlite => FileStream::Sqlite(spawn_sqlite_rows(Arc::clone(self))?),
        })
    }

    /// The bag's message for a raw one: its topic index, and its payload decompressed.
    fn message(
        &self,
        raw: RawMessage,
        bag: &Path,
        compression: BagCompression,
    ) -> Result<BagMessage, BagError> {
        let Some(&topic) = self.topic_of.get(&raw.id) else {
            let what = match (self.untyped.get(&raw.id), &self.format) {
                (Some(name), _) => format!("type (channel {name} has no schema)"),
                (None, Format::Sqlite) => format!("topic id {}", raw.id),
                (None, _) => format!("channel id {}", raw.id),
            };
            return Err(BagError::UnknownTopic {
                path: self.path.clone(),
                what,
            });
        };
        let payload = if compression == BagCompression::Message {
            zstd::stream::decode_all(raw.payload.as_slice()).map_err(|source| BagError::Zstd {
                path: bag.to_owned(),
                source,
            })?
        } else {
            raw.payload
        };
        Ok(BagMessage {
            topic,
            timestamp: raw.timestamp,
            payload,
        })
    }
}

/// An MCAP or I/O failure before the file's path is known to the caller.
enum ReadError {
    Mcap(mcap::McapError),
    Io(std::io::Error),
}

impl ReadError {
    /// Damage found in the file's bytes.
    fn damaged(what: String) -> ReadError {
        ReadError::Io(std::io::Error::new(std::io::ErrorKind::InvalidData, what))
    }

    fn at(self, path: &Path) -> BagError {
        match self {
            ReadError::Mcap(source) => BagError::Mcap {
                path: path.to_owned(),
                source,
            },
            ReadError::Io(source) => BagError::Io {
                path: path.to_owned(),
                source,
            },
        }
    }
}

impl From<mcap::McapError> for ReadError {
    fn from(e: mcap::McapError) -> Self {
        ReadError::Mcap(e)
    }
}

impl From<std::io::Error> for ReadError {
    fn from(e: std::io::Error) -> Self {
        ReadError::Io(e)
    }
}

/// The summary section of an MCAP file, if it has one (read from the end with seeks).
fn read_summary(file: &mut File) -> Result<Option<mcap::Summary>, ReadError> {
    use mcap::sans_io::{SummaryReadEvent, SummaryReader, SummaryReaderOptions};
    layout::check_summary(file)?.map_err(ReadError::damaged)?;
    file.seek(SeekFrom::Start(0))?;
    let size = file.metadata()?.len();
    let mut reader = SummaryReader::new_with_options(SummaryReaderOptions::default().with_file_size(size));
    while let Some(event) = reader.next_event() {
        match event? {
            SummaryReadEvent::ReadRequest(n) => {
                let got = file.read(reader.insert(n))?;
                reader.notify_read(got);
            }
            SummaryReadEvent::SeekRequest(to) => reader.notify_seeked(file.seek(to)?),
        }
    }
    Ok(reader.finish())
}

/// The largest chunk the linear reader decompresses. A chunk holds a few messages (rosbag2
/// closes one at 768 KiB, or at the one message that is larger: a full D455 cloud is about
/// 13 MB); the limit keeps a damaged size field from becoming an allocation.
const MAX_CHUNK_BYTES: u64 = 256 << 20;

/// An MCAP file read from start to end, chunks decompressed as they come.
///
/// The mcap crate's linear reader hands over each chunk whole (`emit_chunks`) and this reader
/// walks the records inside it: mcap 0.26's own walk panics on an uncompressed chunk whose
/// record runs past the chunk's end (an unchecked subtraction, found by fuzz/). Here every
/// length read from the file is checked against the bytes that are there.
struct Linear {
    file: BufReader<File>,
    reader: LinearReader,
    /// Bytes of the file not yet handed to the reader.
    left: u64,
    /// The decompressed records of the chunk being read, and where the next one starts.
    chunk: Vec<u8>,
    at: usize,
}

impl Linear {
    fn new(file: File) -> Linear {
        let left = file.metadata().map_or(u64::MAX, |m| m.len());
        let options = LinearReaderOptions::default()
            .with_emit_chunks(true)
            // No record is longer than the file that holds it.
            .with_record_length_limit(usize::try_from(left).unwrap_or(usize::MAX));
        Linear {
            file: BufReader::new(file),
            reader: LinearReader::new_with_options(options),
            left,
            chunk: Vec::new(),
            at: 0,
        }
    }

    fn next_record(&mut self) -> Result<Option<mcap::records::Record<'static>>, ReadError> {
        loop {
            if let Some(record) = self.next_in_chunk()? {
                return Ok(Some(record));
            }
            match self.read_record()? {
                Some(mcap::records::Record::Chunk { header, data }) => {
                    self.chunk = decompress_chunk(&header, &data)?;
                    self.at = 0;
                }
                other => return Ok(other),
            }
        }
    }

    /// The next record of the current chunk, if it has one left.
    fn next_in_chunk(&mut self) -> Result<Option<mcap::records::Record<'static>>, ReadError> {
        let rest = &self.chunk[self.at..];
        if rest.is_empty() {
            return Ok(None);
        }
        let damaged = ReadError::damaged;
        let Some((&opcode, after)) = rest.split_first() else {
            return Ok(None);
        };
        let len = after
            .get(..8)
            .map(|b| u64::from_le_bytes(b.try_into().expect("8 bytes")))
            .ok_or_else(|| {
                damaged(format!(
                    "a chunk ends inside a record header ({} bytes left)",
                    rest.len()
                ))
            })?;
        let body = usize::try_from(len)
            .ok()
            .and_then(|len| after[8..].get(..len))
            .ok_or_else(|| {
                damaged(format!(
                    "a record in a chunk claims {len} bytes, {} are left in the chunk",
                    after.len() - 8
                ))
            })?;
        layout::check_record(opcode, body).map_err(ReadError::damaged)?;
        let record = mcap::parse_record(opcode, body)?.into_owned();
        self.at += 9 + body.len();
        Ok(Some(record))
    }

    /// The next record of the file, chunks as whole records.
    fn read_record(&mut self) -> Result<Option<mcap::records::Record<'static>>, ReadError> {
        while let Some(event) = self.reader.next_event() {
            match event? {
                LinearReadEvent::ReadRequest(n) => {
                    // A record's length comes from the file: more than what is left of it is a
                    // damaged or truncated file (the reader then sees it end), not an
                    // allocation to make.
                    let n = n.min(usize::try_from(self.left).unwrap_or(usize::MAX));
                    let got = if n == 0 {
                        0
                    } else {
                        self.file.read(self.reader.insert(n))?
                    };
                    self.left = self.left.saturating_sub(got as u64);
                    self.reader.notify_read(got);
                }
                LinearReadEvent::Record { opcode, data } => {
                    layout::check_record(opcode, data).map_err(ReadError::damaged)?;
                    return Ok(Some(mcap::parse_record(opcode, data)?.into_owned()));
                }
            }
        }
        Ok(None)
    }

    fn next_message(&mut self) -> Result<Option<RawMessage>, ReadError> {
        while let Some(record) = self.next_record()? {
            if let mcap::records::Record::Message { header, data } = record {
                return Ok(Some(RawMessage {
                    id: i64::from(header.channel_id),
                    timestamp: header.log_time,
                    payload: data.into_owned(),
                }));
            }
        }
        Ok(None)
    }
}

/// The summary's chunk sizes, before the indexed reader allocates them: a damaged size field
/// is an error, not an allocation.
fn check_chunk_sizes(summary: &mcap::Summary) -> Result<(), ReadError> {
    for c in &summary.chunk_indexes {
        chunk_size(
            c.uncompressed_size,
            &format!("the chunk at byte {}", c.chunk_start_offset),
        )?;
    }
    Ok(())
}

/// A chunk's declared uncompressed size, as `which` declares it, refused past
/// [`MAX_CHUNK_BYTES`].
fn chunk_size(size: u64, which: &str) -> Result<usize, ReadError> {
    if size > MAX_CHUNK_BYTES {
        return Err(ReadError::damaged(format!(
            "{which} declares {size} uncompressed bytes, more than the {MAX_CHUNK_BYTES} this reader takes"
        )));
    }
    Ok(size as usize)
}

/// A chunk's records, decompressed and checked against the sizes and CRC its header gives.
fn decompress_chunk(header: &mcap::records::ChunkHeader, data: &[u8]) -> Result<Vec<u8>, ReadError> {
    let damaged = ReadError::damaged;
    let size = chunk_size(header.uncompressed_size, "a chunk")?;
    let records = match header.compression.as_str() {
        "" => data.to_vec(),
        "zstd" => zstd::bulk::decompress(data, size)
            .map_err(|e| damaged(format!("a zstd chunk does not decompress: {e}")))?,
        other => {
            return Err(damaged(format!(
                "chunk compression {other:?} (this reader takes none or zstd)"
            )))
        }
    };
    if records.len() != size {
        return Err(damaged(format!(
            "a chunk holds {} bytes of records, its header says {size}",
            records.len()
        )));
    }
    // A CRC of zero means none was written.
    if header.uncompressed_crc != 0 && crc32fast::hash(&records) != header.uncompressed_crc {
        return Err(damaged("a chunk's records do not match its CRC".into()));
    }
    Ok(records)
}

/// One pass over one file.
enum FileStream {
    Indexed {
        file: File,
        reader: IndexedReader,
        /// The compressed chunk being handed to the reader, reused.
        chunk: Vec<u8>,
    },
    Linear(Linear),
    Sorted(std::vec::IntoIter<RawMessage>),
    Sqlite(Receiver<Result<RawMessage, BagError>>),
}

impl FileStream {
    fn next(&mut self, path: &Path) -> Result<Option<RawMessage>, BagError> {
        match self {
            FileStream::Indexed { file, reader, chunk } => {
                next_indexed(file, reader, chunk).map_err(|e| e.at(path))
            }
            FileStream::Linear(linear) => linear.next_message().map_err(|e| e.at(path)),
            FileStream::Sorted(messages) => Ok(messages.next()),
            // A closed channel is the end: the thread sends its error before it ends.
            FileStream::Sqlite(rows) => rows.recv().ok().transpose(),
        }
    }
}

fn next_indexed(
    file: &mut File,
    reader: &mut IndexedReader,
    chunk: &mut Vec<u8>,
) -> Result<Option<RawMessage>, ReadError> {
    while let Some(event) = reader.next_event() {
        match event? {
            IndexedReadEvent::ReadChunkRequest { offset, length } => {
                // The chunk index comes from the file: a chunk past its end is damage, not an
                // allocation to make.
                let size = file.metadata()?.len();
                if offset.checked_add(length as u64).is_none_or(|end| end > size) {
                    return Err(ReadError::Io(std::io::Error::new(
                        std::io::ErrorKind::UnexpectedEof,
                        format!("the chunk index names bytes {offset}..+{length}, past the file's {size}"),
                    )));
                }
                file.seek(SeekFrom::Start(offset))?;
                chunk.resize(length, 0);
                file.read_exact(chunk)?;
                if let Some(body) = chunk.get(9..) {
                    layout::check_record(chunk[0], body).map_err(ReadError::damaged)?;
                }
                reader.insert_chunk_record_data(offset, chunk)?;
            }
            IndexedReadEvent::Message { header, data } => {
                return Ok(Some(RawMessage {
                    id: i64::from(header.channel_id),
                    timestamp: header.log_time,
                    payload: data.to_vec(),
                }));
            }
        }
    }
    Ok(None)
}

fn sqlite_err(path: &Path) -> impl Fn(rusqlite::Error) -> BagError + '_ {
    move |source| BagError::Sqlite {
        path: path.to_owned(),
        source,
    }
}

fn open_db(path: &Path) -> rusqlite::Result<rusqlite::Connection> {
    rusqlite::Connection::open_with_flags(
        path,
        rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY | rusqlite::OpenFlags::SQLITE_OPEN_NO_MUTEX,
    )
}

/// A row of a bag's `topics` table.
struct SqliteTopic {
    name: String,
    ros_type: String,
    serialization_format: String,
    offered_qos: String,
}

/// The `topics` table by id (`offered_qos_profiles` is empty in bags older than Foxy's).
fn sqlite_topics(db: &rusqlite::Connection) -> rusqlite::Result<Vec<(i64, SqliteTopic)>> {
    let has_qos = db
        .prepare("SELECT offered_qos_profiles FROM topics LIMIT 0")
        .is_ok();
    let query = if has_qos {
        "SELECT id, name, type, serialization_format, offered_qos_profiles FROM topics"
    } else {
        "SELECT id, name, type, serialization_format, '' FROM topics"
    };
    let mut stmt = db.prepare(query)?;
    let rows = stmt.query_map([], |r| {
        Ok((
            r.get(0)?,
            SqliteTopic {
                name: r.get(1)?,
                ros_type: r.get(2)?,
                serialization_format: r.get(3)?,
                offered_qos: r.get(4)?,
            },
        ))
    })?;
    rows.collect()
}

/// Starts the thread that reads `file`'s messages in time order, rows fetched one at a time.
fn spawn_sqlite_rows(file: Arc<BagFile>) -> Result<Receiver<Result<RawMessage, BagError>>, BagError> {
    // Two rows in flight: the next is read while the current one is used, and no more.
    let (tx, rx) = std::sync::mpsc::sync_channel(2);
    let path = file.path.clone();
    std::thread::Builder::new()
        .name("bag-sqlite".into())
        .spawn(move || {
            if let Err(e) = send_sqlite_rows(&file, &tx) {
                let _ = tx.send(Err(sqlite_err(&file.path)(e)));
            }
        })
        .map_err(io_err(&path))?;
    Ok(rx)
}

fn send_sqlite_rows(file: &BagFile, tx: &SyncSender<Result<RawMessage, BagError>>) -> rusqlite::Result<()> {
    let db = open_db(file.readable())?;
    let mut stmt = db.prepare("SELECT topic_id, timestamp, data FROM messages ORDER BY timestamp, id")?;
    let mut rows = stmt.query([])?;
    while let Some(row) = rows.next()? {
        let raw = RawMessage {
            id: row.get(0)?,
            timestamp: row.get::<_, i64>(1)?.max(0) as u64,
            payload: row.get(2)?,
        };
        if tx.send(Ok(raw)).is_err() {
            // The pass was dropped before its end.
            return Ok(());
        }
    }
    Ok(())
}

/// A bag's messages in timestamp order across its files (ties in file order, then in the
/// order each file gives them), read one at a time. After an error it yields nothing more.
///
/// Made by [`super::Bag::messages`]; each call starts a new pass from the first message.
pub struct BagMessages {
    bag: PathBuf,
    compression: BagCompression,
    files: Vec<Arc<BagFile>>,
    streams: Vec<FileStream>,
    /// Each file's next message, read ahead to compare timestamps.
    heads: Vec<Option<BagMessage>>,
    /// The file whose head was taken last, to read its next message on the next call.
    taken: Option<usize>,
    failed: bool,
}

impl BagMessages {
    pub(super) fn new(
        bag: &Path,
        compression: BagCompression,
        files: &[Arc<BagFile>],
    ) -> Result<Self, BagError> {
        let streams = files.iter().map(BagFile::stream).collect::<Result<Vec<_>, _>>()?;
        let mut messages = BagMessages {
            bag: bag.to_owned(),
            compression,
            files: files.to_vec(),
            streams,
            heads: Vec::new(),
            taken: None,
            failed: false,
        };
        for i in 0..files.len() {
            let head = messages.read(i)?;
            messages.heads.push(head);
        }
        Ok(messages)
    }

    /// File `i`'s next message.
    fn read(&mut self, i: usize) -> Result<Option<BagMessage>, BagError> {
        let file = &self.files[i];
        match self.streams[i].next(&file.path)? {
            Some(raw) => file.message(raw, &self.bag, self.compression).map(Some),
            None => Ok(None),
        }
    }
}

impl Iterator for BagMessages {
    type Item = Result<BagMessage, BagError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.failed {
            return None;
        }
        if let Some(i) = self.taken.take() {
            match self.read(i) {
                Ok(head) => self.heads[i] = head,
                Err(e) => {
                    self.failed = true;
                    return Some(Err(e));
                }
            }
        }
        // The earliest head; `min_by_key` keeps the first of equal keys, so ties go in file order.
        let (i, _) = self
            .heads
            .iter()
            .enumerate()
            .filter_map(|(i, h)| h.as_ref().map(|m| (i, m.timestamp)))
            .min_by_key(|&(_, t)| t)?;
        self.taken = Some(i);
        self.heads[i].take().map(Ok)
    }
}

/// A file in the system temporary folder, removed on drop.
#[derive(Debug)]
struct TempFile {
    path: PathBuf,
}

impl Drop for TempFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

/// Decompresses a file-compressed storage file (one zstd stream) to a temporary file, streaming.
fn decompress(file: &Path, storage: Storage) -> Result<TempFile, BagError> {
    static COUNT: AtomicU64 = AtomicU64::new(0);
    let ext = match storage {
        Storage::Mcap => "mcap",
        Storage::Sqlite3 => "db3",
    };
    let name = format!(
        "dagdiff-bag-{}-{}.{ext}",
        std::process::id(),
        COUNT.fetch_add(1, Ordering::Relaxed)
    );
    let temp = TempFile {
        path: std::env::temp_dir().join(name),
    };
    let source = File::open(file).map_err(io_err(file))?;
    let target = File::options()
        .write(true)
        .create_new(true)
        .open(&temp.path)
        .map_err(io_err(file))?;
    let mut target = BufWriter::new(target);
    zstd::stream::copy_decode(BufReader::new(source), &mut target).map_err(|source| BagError::Zstd {
        path: file.to_owned(),
        source,
    })?;
    target.into_inner().map_err(|e| io_err(file)(e.into_error()))?;
    Ok(temp)
}

#[cfg(test)]
mod tests {
    use super::super::Bag;
    use super::*;

    /// An MCAP file without chunk indexes (read linearly), messages stamped `stamps` in file
    /// order on `/a`, then one on a channel without a schema when `untyped`.
    fn unindexed_mcap(path: &Path, stamps: &[u64], untyped: bool) {
        unindexed_mcap_compressed(path, stamps, untyped, Some(mcap::Compression::Zstd));
    }

    fn unindexed_mcap_compressed(
        path: &Path,
        stamps: &[u64],
        untyped: bool,
        compression: Option<mcap::Compression>,
    ) {
        let file = BufWriter::new(File::create(path).unwrap());
        let mut w = mcap::WriteOptions::new()
            .profile("ros2")
            .compression(compression)
            .emit_chunk_indexes(false)
            .create(file)
            .unwrap();
        let schema = w
            .add_schema("std_msgs/msg/UInt8", "ros2msg", b"uint8 data\n")
            .unwrap();
        let a = w.add_channel(schema, "/a", "cdr", &BTreeMap::new()).unwrap();
        let bare = w.add_channel(0, "/bare", "cdr", &BTreeMap::new()).unwrap();
        let mut write = |channel_id, t: u64, value: u8| {
            let header = mcap::records::MessageHeader {
                channel_id,
                sequence: 0,
                log_time: t,
                publish_time: t,
            };
            w.write_to_known_channel(&header, &[0, 1, 0, 0, value]).unwrap();
        };
        for (i, &t) in stamps.iter().enumerate() {
            write(a, t, i as u8);
        }
        if untyped {
            write(bare, 100, 9);
        }
        w.finish().unwrap();
    }

    fn stamps(bag: &Bag) -> Vec<u64> {
        bag.messages().unwrap().map(|m| m.unwrap().timestamp).collect()
    }

    #[test]
    fn mcap_without_chunk_indexes_reads_in_time_order_in_order_or_not() {
        let dir = tempfile::tempdir().unwrap();
        let sorted = dir.path().join("sorted.mcap");
        unindexed_mcap(&sorted, &[10, 20, 20, 30], false);
        let bag = Bag::open(&sorted).unwrap();
        assert!(matches!(
            bag.files[0].format,
            Format::McapLinear { in_order: true }
        ));
        assert_eq!(bag.topics.len(), 1, "the schema-less channel is not a topic");
        assert_eq!(stamps(&bag), [10, 20, 20, 30]);
        let shuffled = dir.path().join("shuffled.mcap");
        unindexed_mcap(&shuffled, &[30, 10, 20, 10], false);
        let bag = Bag::open(&shuffled).unwrap();
        assert!(matches!(
            bag.files[0].format,
            Format::McapLinear { in_order: false }
        ));
        assert_eq!(stamps(&bag), [10, 10, 20, 30]);
        // Equal stamps keep file order.
        let values: Vec<u8> = bag.messages().unwrap().map(|m| m.unwrap().payload[4]).collect();
        assert_eq!(values, [1, 3, 2, 0]);
    }

    #[test]
    fn a_message_on_a_channel_without_schema_is_an_error_naming_it() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bare.mcap");
        unindexed_mcap(&path, &[10], true);
        let bag = Bag::open(&path).unwrap();
        let mut messages = bag.messages().unwrap();
        assert_eq!(messages.next().unwrap().unwrap().timestamp, 10);
        let err = messages.next().unwrap().unwrap_err().to_string();
        assert!(err.contains("/bare has no schema"), "{err}");
        assert!(messages.next().is_none(), "nothing after an error");
    }

    /// Where the first chunk record starts in an MCAP file's bytes.
    fn first_chunk(bytes: &[u8]) -> usize {
        let mut at = 8; // the magic
        loop {
            let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap()) as usize;
            if bytes[at] == 0x06 {
                return at;
            }
            at += 9 + len;
        }
    }

    /// Damaged chunks (found by fuzz/: a record running past its chunk made mcap's own linear
    /// reader panic) are errors naming what is wrong, and intact ones read in both encodings.
    #[test]
    fn damaged_chunks_of_an_unindexed_mcap_are_errors() {
        let dir = tempfile::tempdir().unwrap();
        for compression in [None, Some(mcap::Compression::Zstd)] {
            let path = dir.path().join("plain.mcap");
            unindexed_mcap_compressed(&path, &[10, 20], false, compression);
            assert_eq!(stamps(&Bag::open(&path).unwrap()), [10, 20], "{compression:?}");
        }
        let path = dir.path().join("plain.mcap");
        unindexed_mcap_compressed(&path, &[10, 20], false, None);
        let intact = std::fs::read(&path).unwrap();
        let chunk = first_chunk(&intact);
        // Chunk body: start and end times, uncompressed size, CRC, compression, records length.
        let crc = chunk + 9 + 24;
        let compression_len = u32::from_le_bytes(intact[crc + 4..crc + 8].try_into().unwrap()) as usize;
        let records = crc + 8 + compression_len + 8;
        let open_err = |bytes: &[u8]| {
            let damaged = dir.path().join("damaged.mcap");
            std::fs::write(&damaged, bytes).unwrap();
            match Bag::open(&damaged) {
                Ok(bag) => bag
                    .messages()
                    .unwrap()
                    .find_map(Result::err)
                    .expect("an error")
                    .to_string(),
                Err(e) => e.to_string(),
            }
        };

        let mut bad_crc = intact.clone();
        bad_crc[records + 20] ^= 0xff;
        assert!(open_err(&bad_crc).contains("CRC"), "{}", open_err(&bad_crc));

        // The first record inside the chunk claims more bytes than the chunk holds (CRC off, so
        // the walk itself must catch it).
        let mut overrun = intact.clone();
        overrun[crc..crc + 4].fill(0);
        overrun[records + 1..records + 9].copy_from_slice(&10_000u64.to_le_bytes());
        let e = open_err(&overrun);
        assert!(e.contains("claims 10000 bytes"), "{e}");

        let mut huge = intact;
        huge[chunk + 9 + 16..chunk + 9 + 24].copy_from_slice(&(1u64 << 40).to_le_bytes());
        let e = open_err(&huge);
        assert!(e.contains("uncompressed bytes"), "{e}");
    }

    /// An indexed file whose chunk index declares a chunk larger than any message is refused
    /// at open, before the reader allocates it; one whose compression name runs past its
    /// record (mcap would allocate up to 4 GiB for it) too.
    #[test]
    fn a_summary_with_impossible_sizes_is_refused_at_open() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("indexed.mcap");
        {
            let file = BufWriter::new(File::create(&path).unwrap());
            let mut w = mcap::WriteOptions::new().profile("ros2").create(file).unwrap();
            let schema = w
                .add_schema("std_msgs/msg/UInt8", "ros2msg", b"uint8 data\n")
                .unwrap();
            let a = w.add_channel(schema, "/a", "cdr", &BTreeMap::new()).unwrap();
            let header = mcap::records::MessageHeader {
                channel_id: a,
                sequence: 0,
                log_time: 5,
                publish_time: 5,
            };
            w.write_to_known_channel(&header, &[0, 1, 0, 0, 7]).unwrap();
            w.finish().unwrap();
        }
        let intact = std::fs::read(&path).unwrap();
        assert_eq!(stamps(&Bag::open(&path).unwrap()), [5]);
        // The footer's summary start, then the chunk index among the summary's records.
        let footer = intact.len() - 8 - 29;
        let mut at = u64::from_le_bytes(intact[footer + 9..footer + 17].try_into().unwrap()) as usize;
        while intact[at] != 0x08 {
            at += 9 + u64::from_le_bytes(intact[at + 1..at + 9].try_into().unwrap()) as usize;
        }
        let map_len = u32::from_le_bytes(intact[at + 9 + 32..at + 9 + 36].try_into().unwrap()) as usize;
        let compression = at + 9 + 36 + map_len + 8;
        let name_len = u32::from_le_bytes(intact[compression..compression + 4].try_into().unwrap()) as usize;
        let uncompressed = compression + 4 + name_len + 8;
        let open_err = |edit: &dyn Fn(&mut Vec<u8>)| {
            let mut bytes = intact.clone();
            bytes[footer + 25..footer + 29].fill(0); // no summary CRC to check
            edit(&mut bytes);
            let damaged = dir.path().join("damaged.mcap");
            std::fs::write(&damaged, bytes).unwrap();
            Bag::open(&damaged).unwrap_err().to_string()
        };
        let e = open_err(&|b| b[uncompressed..uncompressed + 8].copy_from_slice(&(1u64 << 56).to_le_bytes()));
        assert!(e.contains("uncompressed bytes"), "{e}");
        let e = open_err(&|b| b[compression..compression + 4].copy_from_slice(&u32::MAX.to_le_bytes()));
        assert!(e.contains("record 0x08") && e.contains("runs past"), "{e}");
    }
}
