//! stage: nms
