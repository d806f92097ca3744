//! CDR (XCDR1) payloads as ROS 2 stores them in bags: a 4-byte encapsulation header, then the
//! message body.
//!
//! The header's second byte says the byte order: `00 00` is CDR big endian, `00 01` CDR little
//! endian (what every ROS 2 machine in practice writes). Alignment inside the body is relative
//! to the body's start, which is also how a DDS writer lays out a sample; so a body taken from a
//! bag can be handed to a DDS writer unchanged ([`RawCdr`]).

use byteorder::{BigEndian, LittleEndian};
use serde::de::DeserializeOwned;
use serde::ser::SerializeTuple;
use serde::Serialize;

use rustdds::cdr_encoding;

/// The encapsulation header of a little-endian CDR payload.
const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// What went wrong with a CDR payload.
#[derive(Debug, thiserror::Error)]
pub enum CdrError {
    /// Fewer than the 4 header bytes.
    #[error("CDR payload of {0} bytes: expected at least the 4-byte encapsulation header")]
    TooShort(usize),
    /// An encapsulation other than plain CDR (e.g. PL_CDR or XCDR2).
    #[error("CDR encapsulation {0:#06x}: expected 0x0000 (CDR_BE) or 0x0001 (CDR_LE)")]
    Encapsulation(u16),
    /// The body did not decode as the expected type.
    #[error("CDR body does not decode as {type_name}: {message}")]
    Decode {
        /// The Rust type it was decoded as.
        type_name: &'static str,
        /// The CDR decoder's error.
        message: String,
    },
    /// The value could not be encoded.
    #[error("cannot encode {type_name} as CDR: {message}")]
    Encode {
        /// The Rust type of the value.
        type_name: &'static str,
        /// The CDR encoder's error.
        message: String,
    },
}

fn encapsulation(payload: &[u8]) -> Result<(bool, &[u8]), CdrError> {
    if payload.len() < 4 {
        return Err(CdrError::TooShort(payload.len()));
    }
    match u16::from_be_bytes([payload[0], payload[1]]) {
        0x0000 => Ok((false, &payload[4..])),
        0x0001 => Ok((true, &payload[4..])),
        other => Err(CdrError::Encapsulation(other)),
    }
}

/// Decodes a payload with its encapsulation header into `T`.
pub fn decode<T: DeserializeOwned>(payload: &[u8]) -> Result<T, CdrError> {
    let (little, body) = encapsulation(payload)?;
    let decoded = if little {
        cdr_encoding::from_bytes::<T, LittleEndian>(body)
    } else {
        cdr_encoding::from_bytes::<T, BigEndian>(body)
    };
    decoded.map(|(v, _)| v).map_err(|e| CdrError::Decode {
        type_name: std::any::type_name::<T>(),
        message: e.to_string(),
    })
}

/// Encodes `msg` as a little-endian CDR payload, header included.
pub fn encode<T: Serialize>(msg: &T) -> Result<Vec<u8>, CdrError> {
    let body = cdr_encoding::to_vec::<T, LittleEndian>(msg).map_err(|e| CdrError::Encode {
        type_name: std::any::type_name::<T>(),
        message: e.to_string(),
    })?;
    let mut payload = Vec::with_capacity(body.len() + 4);
    payload.extend_from_slice(&CDR_LE_HEADER);
    payload.extend_from_slice(&body);
    Ok(payload)
}

/// An already-encoded little-endian CDR body of any type, for republishing bag messages
/// without knowing their types.
///
/// It serializes as its bytes one after another (a tuple of `u8`, which CDR writes with no
/// length and no padding), so a DDS writer sends exactly the bytes the bag holds.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RawCdr {
    /// The body, without the encapsulation header.
    pub body: Vec<u8>,
}

impl RawCdr {
    /// Takes a bag payload; only little-endian payloads qualify, because DDS writers here declare
    /// CDR_LE and a big-endian body would then be misread.
    pub fn from_payload(payload: &[u8]) -> Result<RawCdr, CdrError> {
        match encapsulation(payload)? {
            (true, body) => Ok(RawCdr { body: body.to_vec() }),
            (false, _) => Err(CdrError::Encapsulation(0x0000)),
        }
    }
}

impl Serialize for RawCdr {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut tuple = serializer.serialize_tuple(self.body.len())?;
        for b in &self.body {
            tuple.serialize_element(b)?;
        }
        tuple.end()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    struct Sample {
        flag: bool,
        value: f64,
        name: String,
        #[serde(with = "serde_bytes")]
        data: Vec<u8>,
        tail: u32,
    }

    fn sample() -> Sample {
        Sample {
            flag: true,
            value: -2.5,
            name: "camera1".into(),
            data: vec![1, 2, 3],
            tail: 7,
        }
    }

    #[test]
    fn encode_then_decode_gives_the_value_back_with_padding_after_bool() {
        let payload = encode(&sample()).unwrap();
        assert_eq!(&payload[..4], &CDR_LE_HEADER);
        // bool at 0, then the f64 aligned to 8 within the body.
        assert_eq!(payload[4], 1);
        assert_eq!(&payload[12..20], &(-2.5f64).to_le_bytes());
        assert_eq!(decode::<Sample>(&payload).unwrap(), sample());
    }

    #[test]
    fn big_endian_payloads_decode_and_other_encapsulations_fail() {
        let mut be = vec![0x00, 0x00, 0x00, 0x00];
        be.extend(cdr_encoding::to_vec::<Sample, BigEndian>(&sample()).unwrap());
        assert_eq!(decode::<Sample>(&be).unwrap(), sample());
        assert!(matches!(decode::<Sample>(&[0, 1]), Err(CdrError::TooShort(2))));
        let pl_cdr = [0x00, 0x03, 0, 0, 1, 2, 3, 4];
        assert!(matches!(
            decode::<Sample>(&pl_cdr),
            Err(CdrError::Encapsulation(3))
        ));
        assert!(matches!(
            RawCdr::from_payload(&be),
            Err(CdrError::Encapsulation(0))
        ));
    }

    #[test]
    fn truncated_body_is_a_decode_error() {
        let payload = encode(&sample()).unwrap();
        let err = decode::<Sample>(&payload[..payload.len() - 6]).unwrap_err();
        assert!(matches!(err, CdrError::Decode { .. }), "{err}");
    }

    #[test]
    fn raw_body_reencodes_byte_for_byte() {
        let payload = encode(&sample()).unwrap();
        let raw = RawCdr::from_payload(&payload).unwrap();
        let again = encode(&raw).unwrap();
        assert_eq!(again, payload);
    }
}
