//! stage: orient
