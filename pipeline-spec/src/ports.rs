//! A node's ports, declared once as typed constants.
//!
//! A node kind's library declares each port as a constant (`In<MocapFrame>`, `OptIn<..>`,
//! `Out<..>`, `OptOut<..>`). Its [`crate::NodeKindDescriptor`] lists the constants'
//! [`PortDescriptor`]s, and its `main` opens the same constants on the bus, so a renamed port or
//! a sample type that does not match the descriptor fails to compile instead of at run time.

use crate::PortDescriptor;
use bus_types::BusSample;
use core::marker::PhantomData;

macro_rules! typed_port {
    ($(#[$doc:meta])* $name:ident, required: $required:expr) => {
        $(#[$doc])*
        pub struct $name<T> {
            name: &'static str,
            // `fn() -> T`: the port names a type, it holds no sample (Send, Sync, Copy for any T).
            sample: PhantomData<fn() -> T>,
        }

        impl<T: BusSample> $name<T> {
            /// The port called `name` in pipeline files.
            pub const fn new(name: &'static str) -> Self {
                Self { name, sample: PhantomData }
            }

            /// The name pipeline files wire.
            pub const fn name(&self) -> &'static str {
                self.name
            }

            /// The port as the pipeline validator sees it.
            pub const fn descriptor(&self) -> PortDescriptor {
                PortDescriptor { name: self.name, ty: T::TOPIC_TYPE, required: $required }
            }
        }

        impl<T> Clone for $name<T> {
            fn clone(&self) -> Self {
                *self
            }
        }

        impl<T> Copy for $name<T> {}

        impl<T> core::fmt::Debug for $name<T> {
            fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
                write!(f, "{}({:?})", stringify!($name), self.name)
            }
        }
    };
}

typed_port!(
    /// An input the pipeline must wire.
    In, required: true
);
typed_port!(
    /// An input the node reads when the pipeline wires it.
    OptIn, required: false
);
// Outputs are never required by the validator (an unread output is allowed); whether the node
// must have it is the node's call: `Out` must be declared in the pipeline, `OptOut` may be left out.
typed_port!(
    /// An output the node always writes.
    Out, required: false
);
typed_port!(
    /// An output the node writes only when the pipeline declares it (trials a source may forward).
    OptOut, required: false
);

#[cfg(test)]
mod tests {
    use super::*;
    use bus_types::{MocapFrame, TopicType, TrialAnnotation};

    const MOCAP: In<MocapFrame> = In::new("mocap");
    const TRIALS: OptIn<TrialAnnotation> = OptIn::new("trials");
    const PORTS: &[PortDescriptor] = &[MOCAP.descriptor(), TRIALS.descriptor()];

    #[test]
    fn a_typed_port_describes_itself_with_its_sample_type() {
        assert_eq!(PORTS[0], PortDescriptor { name: "mocap", ty: TopicType::MocapFrame, required: true });
        assert_eq!(PORTS[1], PortDescriptor { name: "trials", ty: TopicType::TrialAnnotation, required: false });
        assert_eq!(format!("{TRIALS:?}"), "OptIn(\"trials\")");
    }
}
