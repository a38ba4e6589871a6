//! Pictures of a pipeline: Mermaid (renders on GitHub) and Graphviz DOT.

use crate::model::Pipeline;
use std::fmt::Write;

/// A Mermaid flowchart: one box per node (`id [kind]`), one labelled edge per subscription.
pub fn mermaid(pipeline: &Pipeline) -> String {
    let mut out = String::from("flowchart LR\n");
    for node in &pipeline.nodes {
        let _ = writeln!(out, "    {}[\"{}<br/><i>{}</i>\"]", mermaid_id(&node.id), node.id, node.kind);
    }
    for topic in &pipeline.topics {
        for (subscriber, input) in &topic.subscribers {
            let _ = writeln!(
                out,
                "    {} -- \"{} ({}) → {}\" --> {}",
                mermaid_id(&topic.publisher),
                topic.name,
                topic.ty,
                input,
                mermaid_id(subscriber)
            );
        }
    }
    out
}

fn mermaid_id(id: &str) -> String {
    id.replace('-', "_")
}

/// A Graphviz digraph with the same content as [`mermaid`].
pub fn dot(pipeline: &Pipeline) -> String {
    let mut out = format!("digraph \"{}\" {{\n    rankdir=LR;\n    node [shape=box];\n", pipeline.name);
    for node in &pipeline.nodes {
        let _ = writeln!(out, "    \"{}\" [label=\"{}\\n({})\"];", node.id, node.id, node.kind);
    }
    for topic in &pipeline.topics {
        for (subscriber, input) in &topic.subscribers {
            let _ = writeln!(
                out,
                "    \"{}\" -> \"{}\" [label=\"{} ({}) -> {}\"];",
                topic.publisher, subscriber, topic.name, topic.ty, input
            );
        }
    }
    out.push_str("}\n");
    out
}
