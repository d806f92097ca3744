//! rosbag2 bags: reading MCAP and sqlite3 (`.db3`) storage, writing MCAP.
//!
//! A bag is a folder with `metadata.yaml` and one or more storage files, or a single storage
//! file. Three kinds of compression occur and all are read: MCAP chunk compression (zstd, inside
//! the file; the mcap crate undoes it), rosbag2 *file* compression (the whole storage file is
//! zstd-compressed, `x.mcap.zstd`), and rosbag2 *message* compression (each payload is a zstd
//! frame). Payloads are CDR with the 4-byte encapsulation header (see [`crate::ros::cdr`]).
//!
//! Reading streams: [`Bag::open`] reads the topics, and [`Bag::messages`] yields the messages
//! one at a time in timestamp order across the bag's files, so a bag of any length is read in
//! the memory of a few messages (see `read.rs` for how each storage does it). File compression
//! is undone to a temporary file per storage file, which needs that much free space in the
//! system temporary folder while the bag is open.
//!
//! The writer produces what `ros2 bag record -s mcap` does: an MCAP file with profile `ros2`,
//! `ros2msg` schemas, `cdr` channels carrying `offered_qos_profiles` metadata, zstd chunks, and
//! a version 9 `metadata.yaml`, which the `rosbags` library and `ros2 bag` read.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::{Deserialize, Serialize};

mod layout;
mod read;

use read::BagFile;
pub use read::BagMessages;

/// What went wrong with a bag.
#[derive(Debug, thiserror::Error)]
pub enum BagError {
    /// Reading or writing a file of the bag failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// `metadata.yaml` did not parse or lacks a field.
    #[error("{path}: bad rosbag2 metadata: {message}")]
    Metadata {
        /// The `metadata.yaml` file.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// A storage or compression this reader does not handle.
    #[error("{path}: {what}: expected {expected}")]
    Unsupported {
        /// The bag or storage file.
        path: PathBuf,
        /// What was found, e.g. `storage_identifier "rosbag_v2"`.
        what: String,
        /// What the reader handles instead.
        expected: String,
    },
    /// An MCAP file did not parse or write.
    #[error("{path}: MCAP: {source}")]
    Mcap {
        /// The MCAP file.
        path: PathBuf,
        /// The mcap crate's error.
        source: mcap::McapError,
    },
    /// A `.db3` file could not be queried.
    #[error("{path}: sqlite3: {source}")]
    Sqlite {
        /// The `.db3` file.
        path: PathBuf,
        /// rusqlite's error.
        source: rusqlite::Error,
    },
    /// A zstd frame (file or message compression) did not decompress.
    #[error("{path}: zstd: {source}")]
    Zstd {
        /// The compressed storage file, or the bag a compressed message is from.
        path: PathBuf,
        /// zstd's error.
        source: std::io::Error,
    },
    /// A message names a topic the bag does not declare.
    #[error("{path}: message on unknown {what}")]
    UnknownTopic {
        /// The storage file.
        path: PathBuf,
        /// The id the message names, e.g. `channel id 3`.
        what: String,
    },
    /// Writing: a message for a topic that was not added first.
    #[error("topic {0} was not added to the bag writer")]
    TopicNotAdded(String),
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> BagError + '_ {
    move |source| BagError::Io {
        path: path.to_owned(),
        source,
    }
}

/// Reliability of a recorded publisher.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reliability {
    /// Samples are resent until acknowledged.
    Reliable,
    /// Samples are sent once; a lost one is not resent.
    BestEffort,
}

/// Durability of a recorded publisher.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Durability {
    /// Late-joining subscribers get only what is published after they join.
    Volatile,
    /// Late-joining subscribers also get the last `depth` samples already published.
    TransientLocal,
}

/// The QoS a recorded publisher offered: what replay needs to publish like it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OfferedQos {
    /// Whether lost samples are resent.
    pub reliability: Reliability,
    /// Whether late joiners get samples published before they joined.
    pub durability: Durability,
    /// `Some(depth)` for keep-last, `None` for keep-all.
    pub depth: Option<usize>,
}

impl OfferedQos {
    /// ROS's default profile: reliable, volatile, keep-last 10 (what `ros2 bag play` falls back
    /// to when a bag records no QoS).
    pub const ROS_DEFAULT: OfferedQos = OfferedQos {
        reliability: Reliability::Reliable,
        durability: Durability::Volatile,
        depth: Some(10),
    };

    /// Parses the `offered_qos_profiles` value: a YAML list of profiles, either as text (the
    /// storage files and version <= 8 metadata) or already structured (version 9 metadata), with
    /// enum values as names (`reliable`) or as the rmw integers (`1`). An empty value gives no
    /// profiles; unknown or system-default values fall back to ROS's defaults.
    fn parse_profiles(value: &serde_yaml::Value) -> Result<Vec<OfferedQos>, String> {
        let list = match value {
            serde_yaml::Value::String(text) if text.trim().is_empty() => return Ok(Vec::new()),
            serde_yaml::Value::String(text) => serde_yaml::from_str::<serde_yaml::Value>(text)
                .map_err(|e| format!("offered_qos_profiles is not YAML: {e}"))?,
            serde_yaml::Value::Null => return Ok(Vec::new()),
            other => other.clone(),
        };
        let serde_yaml::Value::Sequence(items) = list else {
            return Err("offered_qos_profiles: expected a list of profiles".into());
        };
        Ok(items.iter().map(Self::parse_one).collect())
    }

    fn parse_one(item: &serde_yaml::Value) -> OfferedQos {
        // The rmw enums: names as version 9 writes them, integers as older versions do.
        let field = |key: &str| -> Option<String> {
            match item.get(key)? {
                serde_yaml::Value::String(s) => Some(s.to_ascii_lowercase()),
                serde_yaml::Value::Number(n) => Some(n.to_string()),
                _ => None,
            }
        };
        let reliability = match field("reliability").as_deref() {
            Some("best_effort") | Some("2") => Reliability::BestEffort,
            _ => Reliability::Reliable,
        };
        let durability = match field("durability").as_deref() {
            Some("transient_local") | Some("1") => Durability::TransientLocal,
            _ => Durability::Volatile,
        };
        let depth = item
            .get("depth")
            .and_then(serde_yaml::Value::as_u64)
            .map(|d| d as usize);
        let depth = match field("history").as_deref() {
            Some("keep_all") | Some("2") => None,
            _ => Some(depth.filter(|d| *d > 0).unwrap_or(10)),
        };
        OfferedQos {
            reliability,
            durability,
            depth,
        }
    }

    /// One profile in the version 9 `metadata.yaml` form (names, not integers).
    fn to_yaml(self) -> serde_yaml::Value {
        let (history, depth) = match self.depth {
            Some(d) => ("keep_last", d),
            None => ("keep_all", 0),
        };
        let zero = || {
            let mut m = serde_yaml::Mapping::new();
            m.insert("sec".into(), 0.into());
            m.insert("nsec".into(), 0.into());
            serde_yaml::Value::Mapping(m)
        };
        let mut m = serde_yaml::Mapping::new();
        m.insert("history".into(), history.into());
        m.insert("depth".into(), (depth as u64).into());
        let reliability = match self.reliability {
            Reliability::Reliable => "reliable",
            Reliability::BestEffort => "best_effort",
        };
        m.insert("reliability".into(), reliability.into());
        let durability = match self.durability {
            Durability::Volatile => "volatile",
            Durability::TransientLocal => "transient_local",
        };
        m.insert("durability".into(), durability.into());
        m.insert("deadline".into(), zero());
        m.insert("lifespan".into(), zero());
        m.insert("liveliness".into(), "automatic".into());
        m.insert("liveliness_lease_duration".into(), zero());
        m.insert("avoid_ros_namespace_conventions".into(), false.into());
        serde_yaml::Value::Mapping(m)
    }

    /// The profile as ros2-client QoS (blocking writes wait up to 100 ms when the reader's
    /// history is full, like rmw's default).
    pub fn to_ros(self) -> ros2_client::QosProfile {
        use ros2_client::qos::{History, WhenFull};
        let mut q = ros2_client::QosProfile::publisher_default();
        q = match self.reliability {
            Reliability::Reliable => q.reliability_reliable(WhenFull::DEFAULT),
            Reliability::BestEffort => q.reliability_best_effort(),
        };
        q = q.durability(match self.durability {
            Durability::Volatile => ros2_client::qos::Durability::Volatile,
            Durability::TransientLocal => ros2_client::qos::Durability::TransientLocal,
        });
        q.history(match self.depth {
            Some(depth) => History::KeepLast { depth },
            None => History::KeepAll,
        })
    }
}

/// A topic recorded in a bag.
#[derive(Debug, Clone, PartialEq)]
pub struct BagTopic {
    /// Topic name, e.g. `/camera1/camera1/depth/color/points`.
    pub name: String,
    /// `pkg/msg/Type`.
    pub ros_type: String,
    /// Payload encoding; `cdr` for every ROS 2 bag this reader accepts.
    pub serialization_format: String,
    /// What the recorded publishers offered (empty when not recorded).
    pub offered_qos: Vec<OfferedQos>,
}

impl BagTopic {
    /// The QoS to replay with: the recorded publishers' when they agree, else (or when none was
    /// recorded) ROS's default profile, as `ros2 bag play` does.
    pub fn replay_qos(&self) -> OfferedQos {
        match self.offered_qos.split_first() {
            Some((first, rest)) if rest.iter().all(|q| q == first) => *first,
            _ => OfferedQos::ROS_DEFAULT,
        }
    }
}

/// One recorded message.
#[derive(Debug, Clone, PartialEq)]
pub struct BagMessage {
    /// Index into [`Bag::topics`].
    pub topic: usize,
    /// Receive time, nanoseconds since the epoch.
    pub timestamp: u64,
    /// CDR payload with its encapsulation header, decompressed.
    pub payload: Vec<u8>,
}

/// Storage plugin of a bag file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Storage {
    /// `.mcap` files (the `mcap` plugin, rosbag2's default since Iron).
    Mcap,
    /// `.db3` sqlite3 databases (the `sqlite3` plugin).
    Sqlite3,
}

/// rosbag2's own compression (MCAP chunk compression is separate and invisible here).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BagCompression {
    /// Storage files and payloads as written.
    None,
    /// Each storage file is one zstd stream.
    File,
    /// Each message payload is one zstd frame.
    Message,
}

/// An opened bag: its storage, compression and topics. [`Bag::messages`] reads its messages,
/// one at a time, in time order.
#[derive(Debug, Clone)]
pub struct Bag {
    /// Where it was opened from.
    pub path: PathBuf,
    /// The storage plugin of its files.
    pub storage: Storage,
    /// rosbag2's file or message compression, from `metadata.yaml`.
    pub compression: BagCompression,
    /// Every topic of every file (MCAP channels without a schema left out).
    pub topics: Vec<BagTopic>,
    files: Vec<Arc<BagFile>>,
}

/// The subset of `metadata.yaml` the reader needs.
#[derive(Debug, Deserialize)]
struct MetadataFile {
    rosbag2_bagfile_information: BagfileInformation,
}

#[derive(Debug, Deserialize)]
struct BagfileInformation {
    version: u32,
    storage_identifier: String,
    relative_file_paths: Vec<String>,
    #[serde(default)]
    compression_format: String,
    #[serde(default)]
    compression_mode: String,
}

fn storage_of(name: &str, path: &Path) -> Result<Storage, BagError> {
    match name {
        "mcap" => Ok(Storage::Mcap),
        "sqlite3" => Ok(Storage::Sqlite3),
        other => Err(BagError::Unsupported {
            path: path.to_owned(),
            what: format!("storage_identifier {other:?}"),
            expected: "mcap or sqlite3".into(),
        }),
    }
}

impl Bag {
    /// Opens a bag folder (with `metadata.yaml`) or a single `.mcap` / `.db3` file and reads its
    /// topics; messages are read by [`Bag::messages`]. A file-compressed bag's files are
    /// decompressed here, each to a temporary file that lives as long as the bag.
    pub fn open(path: &Path) -> Result<Bag, BagError> {
        let (storage, compression, files) = if path.is_dir() {
            Self::read_metadata(path)?
        } else {
            let storage = match path.extension().and_then(|e| e.to_str()) {
                Some("mcap") => Storage::Mcap,
                Some("db3") => Storage::Sqlite3,
                _ => {
                    return Err(BagError::Unsupported {
                        path: path.to_owned(),
                        what: "file type".into(),
                        expected: "a bag folder, a .mcap or a .db3 file".into(),
                    })
                }
            };
            (storage, BagCompression::None, vec![path.to_owned()])
        };
        let mut topics = Vec::new();
        let files = files
            .iter()
            .map(|f| BagFile::open(f, storage, compression, &mut topics).map(Arc::new))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Bag {
            path: path.to_owned(),
            storage,
            compression,
            topics,
            files,
        })
    }

    /// A pass over every message of every file, ordered by timestamp (ties in file order),
    /// read one at a time: memory holds a few messages, not the bag. Each call starts again
    /// from the first message.
    pub fn messages(&self) -> Result<BagMessages, BagError> {
        BagMessages::new(&self.path, self.compression, &self.files)
    }

    fn read_metadata(dir: &Path) -> Result<(Storage, BagCompression, Vec<PathBuf>), BagError> {
        let file = dir.join("metadata.yaml");
        let text = std::fs::read_to_string(&file).map_err(io_err(&file))?;
        let meta: MetadataFile = serde_yaml::from_str(&text).map_err(|e| BagError::Metadata {
            path: file.clone(),
            message: e.to_string(),
        })?;
        let info = meta.rosbag2_bagfile_information;
        if info.version > 9 {
            return Err(BagError::Unsupported {
                path: file,
                what: format!("metadata version {}", info.version),
                expected: "version 9 or older".into(),
            });
        }
        let storage = storage_of(&info.storage_identifier, &file)?;
        let compression = match info.compression_mode.to_ascii_lowercase().as_str() {
            "" | "none" => BagCompression::None,
            mode => {
                if info.compression_format != "zstd" {
                    return Err(BagError::Unsupported {
                        path: file,
                        what: format!("compression_format {:?}", info.compression_format),
                        expected: "zstd".into(),
                    });
                }
                match mode {
                    "file" => BagCompression::File,
                    "message" => BagCompression::Message,
                    other => {
                        return Err(BagError::Unsupported {
                            path: file,
                            what: format!("compression_mode {other:?}"),
                            expected: "none, file or message".into(),
                        })
                    }
                }
            }
        };
        // Paths are stored relative to the bag folder (older bags include the folder name).
        let files = info
            .relative_file_paths
            .iter()
            .map(|p| {
                let direct = dir.join(p);
                if direct.exists() {
                    direct
                } else {
                    dir.join(Path::new(p).file_name().unwrap_or_default())
                }
            })
            .collect();
        Ok((storage, compression, files))
    }

    /// The topic's index by name.
    pub fn topic(&self, name: &str) -> Option<usize> {
        self.topics.iter().position(|t| t.name == name)
    }
}

/// The index of a topic in `topics`, adding it if new; a topic seen again keeps its first
/// description.
fn topic_index(topics: &mut Vec<BagTopic>, topic: BagTopic) -> usize {
    if let Some(i) = topics.iter().position(|t| t.name == topic.name) {
        i
    } else {
        topics.push(topic);
        topics.len() - 1
    }
}

/// Counts per topic for `metadata.yaml`.
#[derive(Debug, Clone)]
struct WrittenTopic {
    topic: BagTopic,
    channel: u16,
    count: u64,
}

/// Writes a rosbag2 bag with MCAP storage (zstd chunk compression) and its `metadata.yaml`.
///
/// ```no_run
/// # use dagdiff::ros::bag::{BagWriter, OfferedQos};
/// let mut bag = BagWriter::create(std::path::Path::new("out/capture")).unwrap();
/// bag.add_topic("/chatter", "std_msgs/msg/String", "string data\n", &[OfferedQos::ROS_DEFAULT])
///     .unwrap();
/// bag.write("/chatter", 1_700_000_000_000_000_000, &[0, 1, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0])
///     .unwrap();
/// bag.finish().unwrap();
/// ```
pub struct BagWriter {
    dir: PathBuf,
    file_name: String,
    writer: mcap::Writer<BufWriter<File>>,
    topics: Vec<WrittenTopic>,
    first: Option<u64>,
    last: u64,
    sequence: u32,
}

impl BagWriter {
    /// Creates the bag folder (which must not exist yet, as with `ros2 bag record -o`).
    pub fn create(dir: &Path) -> Result<BagWriter, BagError> {
        if dir.exists() {
            return Err(BagError::Io {
                path: dir.to_owned(),
                source: std::io::Error::new(std::io::ErrorKind::AlreadyExists, "bag folder exists already"),
            });
        }
        std::fs::create_dir_all(dir).map_err(io_err(dir))?;
        let stem = dir
            .file_name()
            .and_then(|n| n.to_str())
            .unwrap_or("bag")
            .to_string();
        let file_name = format!("{stem}_0.mcap");
        let path = dir.join(&file_name);
        let file = File::create(&path).map_err(io_err(&path))?;
        let writer = mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!("dagdiff-", env!("CARGO_PKG_VERSION")))
            .compression(Some(mcap::Compression::Zstd))
            .create(BufWriter::new(file))
            .map_err(|source| BagError::Mcap {
                path: path.clone(),
                source,
            })?;
        Ok(BagWriter {
            dir: dir.to_owned(),
            file_name,
            writer,
            topics: Vec::new(),
            first: None,
            last: 0,
            sequence: 0,
        })
    }

    fn mcap_err(&self) -> impl FnOnce(mcap::McapError) -> BagError + '_ {
        move |source| BagError::Mcap {
            path: self.dir.join(&self.file_name),
            source,
        }
    }

    /// Declares a topic: its type (`pkg/msg/Type`), full `ros2msg` definition (see
    /// [`crate::ros::msgs::message_definition`]) and the QoS its publisher offered.
    pub fn add_topic(
        &mut self,
        name: &str,
        ros_type: &str,
        definition: &str,
        offered_qos: &[OfferedQos],
    ) -> Result<(), BagError> {
        if self.topics.iter().any(|t| t.topic.name == name) {
            return Ok(());
        }
        let schema = self
            .writer
            .add_schema(ros_type, "ros2msg", definition.as_bytes())
            .map_err(|source| BagError::Mcap {
                path: self.dir.join(&self.file_name),
                source,
            })?;
        let qos_text = qos_yaml_text(offered_qos);
        let metadata = BTreeMap::from([("offered_qos_profiles".to_string(), qos_text)]);
        let channel = self
            .writer
            .add_channel(schema, name, "cdr", &metadata)
            .map_err(|source| BagError::Mcap {
                path: self.dir.join(&self.file_name),
                source,
            })?;
        self.topics.push(WrittenTopic {
            topic: BagTopic {
                name: name.into(),
                ros_type: ros_type.into(),
                serialization_format: "cdr".into(),
                offered_qos: offered_qos.to_vec(),
            },
            channel,
            count: 0,
        });
        Ok(())
    }

    /// Writes one CDR payload (with its encapsulation header) received at `timestamp` ns.
    pub fn write(&mut self, topic: &str, timestamp: u64, payload: &[u8]) -> Result<(), BagError> {
        let t = self
            .topics
            .iter_mut()
            .find(|t| t.topic.name == topic)
            .ok_or_else(|| BagError::TopicNotAdded(topic.into()))?;
        t.count += 1;
        let header = mcap::records::MessageHeader {
            channel_id: t.channel,
            sequence: self.sequence,
            log_time: timestamp,
            publish_time: timestamp,
        };
        self.sequence = self.sequence.wrapping_add(1);
        self.first = Some(self.first.map_or(timestamp, |f| f.min(timestamp)));
        self.last = self.last.max(timestamp);
        let path = self.dir.join(&self.file_name);
        self.writer
            .write_to_known_channel(&header, payload)
            .map_err(|source| BagError::Mcap { path, source })
    }

    /// Closes the MCAP file and writes `metadata.yaml`; returns the bag folder.
    pub fn finish(mut self) -> Result<PathBuf, BagError> {
        self.writer.finish().map_err(self.mcap_err())?;
        let start = self.first.unwrap_or(0);
        let duration = self.last.saturating_sub(start);
        let count: u64 = self.topics.iter().map(|t| t.count).sum();
        let meta = MetadataOut {
            rosbag2_bagfile_information: InfoOut {
                version: 9,
                storage_identifier: "mcap",
                duration: Nanoseconds {
                    nanoseconds: duration,
                },
                starting_time: NanosecondsSinceEpoch {
                    nanoseconds_since_epoch: start,
                },
                message_count: count,
                topics_with_message_count: self
                    .topics
                    .iter()
                    .map(|t| TopicWithCount {
                        topic_metadata: TopicMetadataOut {
                            name: t.topic.name.clone(),
                            type_name: t.topic.ros_type.clone(),
                            serialization_format: "cdr".into(),
                            offered_qos_profiles: t.topic.offered_qos.iter().map(|q| q.to_yaml()).collect(),
                            type_description_hash: String::new(),
                        },
                        message_count: t.count,
                    })
                    .collect(),
                compression_format: "",
                compression_mode: "",
                relative_file_paths: vec![self.file_name.clone()],
                files: vec![FileOut {
                    path: self.file_name.clone(),
                    starting_time: NanosecondsSinceEpoch {
                        nanoseconds_since_epoch: start,
                    },
                    duration: Nanoseconds {
                        nanoseconds: duration,
                    },
                    message_count: count,
                }],
                custom_data: BTreeMap::new(),
                ros_distro: "jazzy",
            },
        };
        let path = self.dir.join("metadata.yaml");
        let text = serde_yaml::to_string(&meta).map_err(|e| BagError::Metadata {
            path: path.clone(),
            message: e.to_string(),
        })?;
        std::fs::write(&path, text).map_err(io_err(&path))?;
        Ok(self.dir)
    }
}

/// `offered_qos_profiles` as the YAML text the storage files hold.
fn qos_yaml_text(profiles: &[OfferedQos]) -> String {
    if profiles.is_empty() {
        return String::new();
    }
    let list = serde_yaml::Value::Sequence(profiles.iter().map(|q| q.to_yaml()).collect());
    serde_yaml::to_string(&list)
        .unwrap_or_default()
        .trim_end()
        .to_string()
}

#[derive(Serialize)]
struct MetadataOut {
    rosbag2_bagfile_information: InfoOut,
}

#[derive(Serialize)]
struct Nanoseconds {
    nanoseconds: u64,
}

#[derive(Serialize)]
struct NanosecondsSinceEpoch {
    nanoseconds_since_epoch: u64,
}

#[derive(Serialize)]
struct TopicMetadataOut {
    name: String,
    #[serde(rename = "type")]
    type_name: String,
    serialization_format: String,
    offered_qos_profiles: Vec<serde_yaml::Value>,
    type_description_hash: String,
}

#[derive(Serialize)]
struct TopicWithCount {
    topic_metadata: TopicMetadataOut,
    message_count: u64,
}

#[derive(Serialize)]
struct FileOut {
    path: String,
    starting_time: NanosecondsSinceEpoch,
    duration: Nanoseconds,
    message_count: u64,
}

#[derive(Serialize)]
struct InfoOut {
    version: u32,
    storage_identifier: &'static str,
    duration: Nanoseconds,
    starting_time: NanosecondsSinceEpoch,
    message_count: u64,
    topics_with_message_count: Vec<TopicWithCount>,
    compression_format: &'static str,
    compression_mode: &'static str,
    relative_file_paths: Vec<String>,
    files: Vec<FileOut>,
    custom_data: BTreeMap<String, String>,
    ros_distro: &'static str,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn qos_profiles_parse_from_names_integers_and_text() {
        let v9: serde_yaml::Value = serde_yaml::from_str(
            "- {history: keep_last, depth: 5, reliability: best_effort, durability: volatile}",
        )
        .unwrap();
        assert_eq!(
            OfferedQos::parse_profiles(&v9).unwrap(),
            [OfferedQos {
                reliability: Reliability::BestEffort,
                durability: Durability::Volatile,
                depth: Some(5)
            }]
        );
        let v8 =
            serde_yaml::Value::String("- history: 2\n  depth: 0\n  reliability: 1\n  durability: 1\n".into());
        assert_eq!(
            OfferedQos::parse_profiles(&v8).unwrap(),
            [OfferedQos {
                reliability: Reliability::Reliable,
                durability: Durability::TransientLocal,
                depth: None
            }]
        );
        assert!(
            OfferedQos::parse_profiles(&serde_yaml::Value::String(String::new()))
                .unwrap()
                .is_empty()
        );
        assert!(OfferedQos::parse_profiles(&serde_yaml::Value::String("a: 1".into())).is_err());
    }

    #[test]
    fn replay_qos_uses_the_recorded_profile_only_when_publishers_agree() {
        let be = OfferedQos {
            reliability: Reliability::BestEffort,
            durability: Durability::Volatile,
            depth: Some(5),
        };
        let mut topic = BagTopic {
            name: "/a".into(),
            ros_type: "std_msgs/msg/String".into(),
            serialization_format: "cdr".into(),
            offered_qos: vec![be, be],
        };
        assert_eq!(topic.replay_qos(), be);
        topic.offered_qos.push(OfferedQos::ROS_DEFAULT);
        assert_eq!(topic.replay_qos(), OfferedQos::ROS_DEFAULT);
        topic.offered_qos.clear();
        assert_eq!(topic.replay_qos(), OfferedQos::ROS_DEFAULT);
    }

    #[test]
    fn written_bag_reads_back_in_time_order_with_its_qos() {
        let dir = tempfile::tempdir().unwrap();
        let bag_dir = dir.path().join("capture");
        let mut w = BagWriter::create(&bag_dir).unwrap();
        let be = OfferedQos {
            reliability: Reliability::BestEffort,
            durability: Durability::Volatile,
            depth: Some(5),
        };
        w.add_topic("/b", "std_msgs/msg/UInt8", "uint8 data\n", &[be])
            .unwrap();
        w.add_topic("/a", "std_msgs/msg/UInt8", "uint8 data\n", &[])
            .unwrap();
        w.write("/b", 30, &[0, 1, 0, 0, 3]).unwrap();
        w.write("/a", 10, &[0, 1, 0, 0, 1]).unwrap();
        w.write("/b", 20, &[0, 1, 0, 0, 2]).unwrap();
        assert!(matches!(w.write("/c", 1, &[]), Err(BagError::TopicNotAdded(_))));
        w.finish().unwrap();
        assert!(
            BagWriter::create(&bag_dir).is_err(),
            "an existing bag is not overwritten"
        );

        let bag = Bag::open(&bag_dir).unwrap();
        assert_eq!(bag.storage, Storage::Mcap);
        let messages: Vec<BagMessage> = bag.messages().unwrap().map(Result::unwrap).collect();
        let stamps: Vec<u64> = messages.iter().map(|m| m.timestamp).collect();
        assert_eq!(stamps, [10, 20, 30]);
        let values: Vec<u8> = messages.iter().map(|m| m.payload[4]).collect();
        assert_eq!(values, [1, 2, 3]);
        // A second pass starts again from the first message.
        assert_eq!(bag.messages().unwrap().count(), 3);
        let b = &bag.topics[bag.topic("/b").unwrap()];
        assert_eq!(b.offered_qos, [be]);
        assert_eq!(b.ros_type, "std_msgs/msg/UInt8");
        let meta = std::fs::read_to_string(bag_dir.join("metadata.yaml")).unwrap();
        assert!(meta.contains("message_count: 3"), "{meta}");
    }

    #[test]
    fn unknown_files_and_storages_are_refused_by_name() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("x.bag");
        std::fs::write(&f, b"ros1").unwrap();
        let err = Bag::open(&f).unwrap_err().to_string();
        assert!(err.contains("x.bag") && err.contains(".mcap"), "{err}");
        std::fs::write(
            dir.path().join("metadata.yaml"),
            "rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: rosbag_v1\n  relative_file_paths: []\n",
        )
        .unwrap();
        let err = Bag::open(dir.path()).unwrap_err().to_string();
        assert!(err.contains("rosbag_v1"), "{err}");
    }
}
