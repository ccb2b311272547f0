//! The guidance's external interface: the JSON request and response types of SPEC §5 and their
//! validation, used by `ccoguide solve` (and by the HTTP service when it lands).

pub mod dto;
