-- 0021_mesh_chunks.sql — a mesh file stored as chunks (issue 18, part 5;
-- docs/meshes.md#the-service).
--
-- A mesh was one BLOB of meshes.data, which SQLITE_LIMIT_LENGTH (16 MiB on
-- every connection, server/store/store.h) bounded, while a lab's
-- 200,000-triangle binary STL is 10 MB and a mesh file may have 64 MiB
-- (--max-mesh-bytes). The limit stays, for every other value; a mesh file
-- is now the concatenation, in seq order, of its rows of mesh_chunks, each
-- at most STORE_MESH_CHUNK_BYTES (1 MiB), written in the transaction that
-- inserts its meshes row, so a mesh is there whole or not at all.
-- meshes.bytes is its length; the reader checks the chunks add up to it.
-- The meshes stored before move over as one chunk each (at most 16 MiB,
-- which the limit allowed), and meshes.data goes.
CREATE TABLE mesh_chunks (
    mesh_id TEXT    NOT NULL REFERENCES meshes (id),
    seq     INTEGER NOT NULL CHECK (seq >= 0),
    data    BLOB    NOT NULL,
    PRIMARY KEY (mesh_id, seq)
) STRICT;
INSERT INTO mesh_chunks (mesh_id, seq, data) SELECT id, 0, data FROM meshes;
ALTER TABLE meshes DROP COLUMN data;
