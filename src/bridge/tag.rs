//! The tag every sample carries over Zenoh, as its attachment: which message its payload is, so
//! that a receiver refuses another layout before it reads a byte of it.
//!
//! The attachment is UTF-8 text, `type=<type name>;layout=<layout version>;size=<bytes>`, for
//! instance `type=aeroplant::Input::v4;layout=4;size=200`: the message's iceoryx2 type name, the
//! [`LAYOUT_VERSION`] it was built with and its size, the three things iceoryx2 compares when a
//! local process opens a service. Fields are separated by `;`, keys from values by the first `=`;
//! unknown keys are ignored, so that a later version may add some.

use crate::ipc::messages::{INPUT_TYPE_NAME, STATE_TYPE_NAME, TELEMETRY_TYPE_NAME};
use crate::ipc::{InputMsg, StateMsg, TelemetryMsg, LAYOUT_VERSION};

/// What a tag says of a payload.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Tag {
    pub type_name: String,
    pub layout_version: u32,
    pub size: usize,
}

impl Tag {
    /// The tag of one of this build's messages.
    pub fn ours(type_name: &str, size: usize) -> Self {
        Self {
            type_name: type_name.to_string(),
            layout_version: LAYOUT_VERSION,
            size,
        }
    }

    /// The tag of this build's state message.
    pub fn state() -> Self {
        Self::ours(STATE_TYPE_NAME, std::mem::size_of::<StateMsg>())
    }

    /// The tag of this build's input message.
    pub fn input() -> Self {
        Self::ours(INPUT_TYPE_NAME, std::mem::size_of::<InputMsg>())
    }

    /// The tag of this build's telemetry message.
    pub fn telemetry() -> Self {
        Self::ours(TELEMETRY_TYPE_NAME, std::mem::size_of::<TelemetryMsg>())
    }

    /// The attachment text.
    pub fn text(&self) -> String {
        format!(
            "type={};layout={};size={}",
            self.type_name, self.layout_version, self.size
        )
    }

    /// Reads an attachment's text.
    pub fn parse(bytes: &[u8]) -> Result<Self, Refusal> {
        let text = std::str::from_utf8(bytes).map_err(|_| Refusal::Malformed {
            detail: "the attachment is not UTF-8 text".to_string(),
        })?;
        let (mut type_name, mut layout, mut size) = (None, None, None);
        for field in text.split(';').filter(|f| !f.is_empty()) {
            let Some((key, value)) = field.split_once('=') else {
                return Err(Refusal::Malformed {
                    detail: format!("field {field:?} has no '='"),
                });
            };
            match key {
                "type" => type_name = Some(value.to_string()),
                "layout" => {
                    layout = Some(value.parse::<u32>().map_err(|_| Refusal::Malformed {
                        detail: format!("layout {value:?} is not a whole number"),
                    })?)
                }
                "size" => {
                    size = Some(value.parse::<usize>().map_err(|_| Refusal::Malformed {
                        detail: format!("size {value:?} is not a whole number"),
                    })?)
                }
                _ => {}
            }
        }
        let missing = |key: &str| Refusal::Malformed {
            detail: format!("no {key}= field in {text:?}"),
        };
        Ok(Self {
            type_name: type_name.ok_or_else(|| missing("type"))?,
            layout_version: layout.ok_or_else(|| missing("layout"))?,
            size: size.ok_or_else(|| missing("size"))?,
        })
    }

    /// Checks a received sample against this (expected) tag: its attachment and its payload's
    /// length must both say this message.
    pub fn check(&self, attachment: Option<&[u8]>, payload_len: usize) -> Result<(), Refusal> {
        let got = Self::parse(attachment.ok_or(Refusal::NoAttachment)?)?;
        if got.type_name != self.type_name
            || got.layout_version != self.layout_version
            || got.size != self.size
        {
            return Err(Refusal::OtherLayout {
                got: got.text(),
                expected: self.text(),
            });
        }
        if payload_len != self.size {
            return Err(Refusal::Length {
                got: payload_len,
                expected: self.size,
            });
        }
        Ok(())
    }
}

/// Why a sample received over Zenoh was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Refusal {
    /// The sample has no attachment: the sender did not say which message it is.
    #[error("no attachment: every sample must say which message it is (attachment `type=…;layout=…;size=…`)")]
    NoAttachment,
    /// The attachment could not be read.
    #[error("unreadable attachment: {detail}")]
    Malformed { detail: String },
    /// The attachment names another message, layout version or size.
    #[error("another message layout: the sample says `{got}`, this build needs `{expected}`; rebuild the client against the same aeroplant version (or lay out its message from `aeroplant describe --json`)")]
    OtherLayout { got: String, expected: String },
    /// The payload's length is not the one the attachment and this build say.
    #[error("payload of {got} bytes, the message is {expected} bytes")]
    Length { got: usize, expected: usize },
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn our_tag_round_trips_and_passes() {
        let t = Tag::input();
        assert_eq!(
            t.text(),
            format!(
                "type={};layout={};size=168",
                crate::ipc::messages::INPUT_TYPE_NAME,
                crate::ipc::LAYOUT_VERSION
            )
        );
        assert_eq!(Tag::parse(t.text().as_bytes()).unwrap(), t);
        assert_eq!(t.check(Some(t.text().as_bytes()), 168), Ok(()));
    }

    #[test]
    fn other_layouts_and_bad_tags_are_refused() {
        let t = Tag::input();
        let old = "type=aeroplant::Input::v1;layout=1;size=120";
        assert!(matches!(
            t.check(Some(old.as_bytes()), 120),
            Err(Refusal::OtherLayout { .. })
        ));
        assert_eq!(t.check(None, 168), Err(Refusal::NoAttachment));
        assert!(matches!(
            t.check(Some(b"type=aeroplant::Input::v4;layout=x;size=200"), 200),
            Err(Refusal::Malformed { .. })
        ));
        assert!(matches!(
            t.check(Some(b"layout=3;size=200"), 200),
            Err(Refusal::Malformed { .. })
        ));
        assert_eq!(
            t.check(Some(t.text().as_bytes()), 160),
            Err(Refusal::Length {
                got: 160,
                expected: 168
            })
        );
        // Unknown keys are ignored.
        let extra = format!("{};origin=test", t.text());
        assert_eq!(t.check(Some(extra.as_bytes()), 168), Ok(()));
    }
}
