-- 0002_models.sql — model equations (issue 4): stored fits and transfers.
--
-- A fit is immutable once written; the daemon keeps every fit in memory
-- (loaded at start and when created) so /v1/predict never reads SQL.
CREATE TABLE fits (
    id         INTEGER PRIMARY KEY,
    mill       TEXT    NOT NULL,
    quantity   TEXT    NOT NULL,  -- power_total, se_normal_mean, ...
    body       TEXT    NOT NULL,  -- the fit object of GET /v1/fits/{id}
                                  -- (includes the covariance, so the
                                  -- fit can be rebuilt from it)
    created_at INTEGER NOT NULL
) STRICT;

CREATE INDEX fits_mill_quantity ON fits (mill, quantity, id);

-- A transfer: the request, the predicted settings and the ids of the DEM
-- jobs that confirm them. Confirmed values are read from those jobs when
-- the transfer is fetched, never copied, so they cannot go stale.
CREATE TABLE transfers (
    id         INTEGER PRIMARY KEY,
    body       TEXT    NOT NULL,
    created_at INTEGER NOT NULL
) STRICT;
