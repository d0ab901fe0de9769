//! A recipe: the ordered field types of one data package, with precomputed offsets so a package is
//! read or written field by field in place, without allocation.
//!
//! ```
//! use flowrt_runtime::rtde::{FieldType, Recipe, Value};
//! let recipe = Recipe::new(1, vec![FieldType::Double, FieldType::Int32]);
//! let mut buf = [0u8; 64];
//! let n = recipe
//!     .encode(&mut buf, |i, _| if i == 0 { Value::Double(0.5) } else { Value::Int32(7) })
//!     .unwrap();
//! assert_eq!(n, recipe.package_len());
//! let mut seen = Vec::new();
//! recipe.decode(1, &buf[4..n], |i, v| seen.push((i, v))).unwrap();
//! assert_eq!(seen, [(0, Value::Double(0.5)), (1, Value::Int32(7))]);
//! ```

use super::error::{DecodeError, EncodeError};
use super::package::{HEADER_LEN, MAX_PACKAGE_LEN, PackageType, write_header};
use super::{FieldType, Value};

/// Field types of one recipe, in order. Built once at setup; used every period.
#[derive(Clone, Debug, PartialEq)]
pub struct Recipe {
    id: u8,
    types: Vec<FieldType>,
    offsets: Vec<usize>,
    payload_len: usize,
}

/// What the controller answered for one field of a setup request.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum SetupError {
    #[error(
        "RTDE field '{name}' does not exist on this controller (NOT_FOUND): check the spelling against UR's RTDE table and the controller version"
    )]
    NotFound { name: String },
    #[error(
        "RTDE input '{name}' is held by another RTDE client (IN_USE): stop that client or use other registers"
    )]
    InUse { name: String },
    #[error("RTDE field '{name}' came back with unknown type '{ty}'")]
    UnknownType { name: String, ty: String },
    #[error("RTDE setup asked for {asked} fields, the controller answered {answered} types")]
    CountMismatch { asked: usize, answered: usize },
    #[error("RTDE field '{name}' is {got:?} on the controller, flowrt expects {expected:?}")]
    WrongType {
        name: String,
        expected: FieldType,
        got: FieldType,
    },
    #[error(
        "the controller refused the RTDE recipe of {fields} fields (recipe id 0): keep the frequency within the controller's (500 Hz e-Series, 125 Hz CB3) and the package under the size limit"
    )]
    Refused { fields: usize },
    #[error(
        "RTDE setup of {fields} fields makes a {len}-byte data package, over the limit: split the recipe"
    )]
    TooLarge { fields: usize, len: usize },
}

impl Recipe {
    pub fn new(id: u8, types: Vec<FieldType>) -> Recipe {
        let mut offsets = Vec::with_capacity(types.len());
        let mut at = 0;
        for t in &types {
            offsets.push(at);
            at += t.size();
        }
        Recipe {
            id,
            types,
            offsets,
            payload_len: at,
        }
    }

    /// Parses a setup reply's comma-separated types for the `names` that were asked for.
    pub fn from_reply(id: u8, names: &[&str], types: &str) -> Result<Recipe, SetupError> {
        let answered = types.split(',').count();
        if answered != names.len() {
            return Err(SetupError::CountMismatch {
                asked: names.len(),
                answered,
            });
        }
        let types = names
            .iter()
            .zip(types.split(','))
            .map(|(name, ty)| match ty {
                "NOT_FOUND" => Err(SetupError::NotFound {
                    name: name.to_string(),
                }),
                "IN_USE" => Err(SetupError::InUse {
                    name: name.to_string(),
                }),
                _ => FieldType::parse(ty).ok_or_else(|| SetupError::UnknownType {
                    name: name.to_string(),
                    ty: ty.to_string(),
                }),
            })
            .collect::<Result<Vec<_>, _>>()?;
        if id == 0 {
            return Err(SetupError::Refused {
                fields: names.len(),
            });
        }
        let recipe = Recipe::new(id, types);
        if recipe.package_len() > MAX_PACKAGE_LEN {
            return Err(SetupError::TooLarge {
                fields: names.len(),
                len: recipe.package_len(),
            });
        }
        Ok(recipe)
    }

    pub fn id(&self) -> u8 {
        self.id
    }

    pub fn types(&self) -> &[FieldType] {
        &self.types
    }

    /// Bytes of a whole data package of this recipe: header, recipe id, fields.
    pub fn package_len(&self) -> usize {
        HEADER_LEN + 1 + self.payload_len
    }

    /// Checks a data package's payload (after the recipe id) and hands each field to `each`.
    /// Nothing is handed over unless the whole payload is valid.
    pub fn decode(
        &self,
        recipe_id: u8,
        payload: &[u8],
        mut each: impl FnMut(usize, Value),
    ) -> Result<(), DecodeError> {
        if recipe_id != self.id {
            return Err(DecodeError::WrongRecipe {
                expected: self.id,
                got: recipe_id,
            });
        }
        if payload.len() != self.payload_len {
            return Err(DecodeError::DataLength {
                recipe: self.id,
                expected: self.payload_len,
                got: payload.len(),
            });
        }
        for (field, &ty) in self.types.iter().enumerate() {
            if ty == FieldType::Bool && payload[self.offsets[field]] > 1 {
                return Err(DecodeError::BadValue { field, ty });
            }
        }
        for (field, (&ty, &at)) in self.types.iter().zip(&self.offsets).enumerate() {
            let value = Value::read_be(ty, &payload[at..at + ty.size()])
                .ok_or(DecodeError::BadValue { field, ty })?;
            each(field, value);
        }
        Ok(())
    }

    /// Writes a whole data package into `out`, asking `value_of(field, type)` for each field.
    /// Returns the package length.
    pub fn encode(
        &self,
        out: &mut [u8],
        mut value_of: impl FnMut(usize, FieldType) -> Value,
    ) -> Result<usize, EncodeError> {
        let len = self.package_len();
        if out.len() < len {
            return Err(EncodeError::BufferTooSmall {
                needed: len,
                capacity: out.len(),
            });
        }
        write_header(out, len, PackageType::Data)?;
        out[HEADER_LEN] = self.id;
        let fields = &mut out[HEADER_LEN + 1..len];
        for (field, (&ty, &at)) in self.types.iter().zip(&self.offsets).enumerate() {
            let v = value_of(field, ty);
            if v.field_type() != ty {
                return Err(EncodeError::WrongType {
                    field,
                    expected: ty,
                    got: v.field_type(),
                });
            }
            v.write_be(&mut fields[at..at + ty.size()]);
        }
        Ok(len)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reply_errors_name_the_field() {
        let names = ["timestamp", "actual_qq", "input_int_register_24"];
        assert_eq!(
            Recipe::from_reply(1, &names, "DOUBLE,NOT_FOUND,INT32"),
            Err(SetupError::NotFound {
                name: "actual_qq".into()
            })
        );
        assert_eq!(
            Recipe::from_reply(1, &names, "DOUBLE,VECTOR6D,IN_USE"),
            Err(SetupError::InUse {
                name: "input_int_register_24".into()
            })
        );
        assert_eq!(
            Recipe::from_reply(1, &names, "DOUBLE,VECTOR6D"),
            Err(SetupError::CountMismatch {
                asked: 3,
                answered: 2
            })
        );
        assert_eq!(
            Recipe::from_reply(0, &names, "DOUBLE,VECTOR6D,INT32"),
            Err(SetupError::Refused { fields: 3 })
        );
        let r = Recipe::from_reply(4, &names, "DOUBLE,VECTOR6D,INT32").unwrap();
        assert_eq!(r.package_len(), 3 + 1 + 8 + 48 + 4);
        assert_eq!(r.id(), 4);
    }

    #[test]
    fn decode_checks_recipe_length_and_bools_before_handing_out_values() {
        let r = Recipe::new(2, vec![FieldType::Int32, FieldType::Bool]);
        let mut calls = 0;
        assert_eq!(
            r.decode(3, &[0; 5], |_, _| calls += 1),
            Err(DecodeError::WrongRecipe {
                expected: 2,
                got: 3
            })
        );
        assert_eq!(
            r.decode(2, &[0; 4], |_, _| calls += 1),
            Err(DecodeError::DataLength {
                recipe: 2,
                expected: 5,
                got: 4
            })
        );
        assert_eq!(
            r.decode(2, &[0, 0, 0, 1, 9], |_, _| calls += 1),
            Err(DecodeError::BadValue {
                field: 1,
                ty: FieldType::Bool
            })
        );
        assert_eq!(calls, 0);
    }

    #[test]
    fn encode_refuses_a_value_of_the_wrong_type() {
        let r = Recipe::new(1, vec![FieldType::Double]);
        let mut buf = [0u8; 16];
        assert_eq!(
            r.encode(&mut buf, |_, _| Value::Int32(1)),
            Err(EncodeError::WrongType {
                field: 0,
                expected: FieldType::Double,
                got: FieldType::Int32
            })
        );
    }
}
