# The workspace's shape: lines per crate (no crate above 35 % of the project) and no circle
# in the import graph, between crates or between the modules of one crate
# (scripts/structure/import_graph.py).
stage_structure() { python3 scripts/structure/import_graph.py --max-share 0.35; }
