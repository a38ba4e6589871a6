//! The contract between a record and its views: a record lists its fields once
//! ([`JsonRecord::fields`]) and every view (JSON, schema, protobuf, layout) is a [`FieldList`]
//! that visits the list. A leaf, so the views depend on it and not on one another.

use super::field::JsonField;
use serde_json::Value;

/// A struct whose JSON view is the object of its fields, in the order [`Self::fields`] lists
/// them (the order of a schema's `required`; written keys are sorted, as serde_json sorts a map).
pub(crate) trait JsonRecord: Copy + Default {
    fn fields<L: FieldList<Self>>(list: &mut L);
}

/// What a record's field list is visited by. Each field names its JSON key once and reaches
/// its storage through a function, so reading fills a default record and writing reads a copy.
pub(crate) trait FieldList<S> {
    /// A field read and written as its type's view, with a schema of its own.
    fn field_as<T: JsonField>(&mut self, key: &'static str, at: fn(&mut S) -> &mut T, schema: fn() -> Value);
    /// A field that may be absent (recordings made before it existed): absent, it keeps its
    /// default; it is not required by the schema. Written as any field is.
    fn optional<T: JsonField>(&mut self, key: &'static str, at: fn(&mut S) -> &mut T, schema: fn() -> Value) {
        self.field_as(key, at, schema);
    }
    /// A fixed array of which the first `count` entries are filled: only those are written,
    /// and reading fills a prefix of at most `N` and sets the count. `noun` names the entries
    /// in an error ("at most 8 bodies, found 9").
    fn filled<T: JsonField, const N: usize>(
        &mut self,
        key: &'static str,
        noun: &'static str,
        at: fn(&mut S) -> (&mut [T; N], &mut u32),
    );
    /// A value computed from the record, written for readers' convenience and never read back.
    fn derived<T: JsonField>(&mut self, key: &'static str, of: fn(&S) -> T);

    /// A field read and written as its type's view.
    fn field<T: JsonField>(&mut self, key: &'static str, at: fn(&mut S) -> &mut T) {
        self.field_as(key, at, T::schema);
    }
}
