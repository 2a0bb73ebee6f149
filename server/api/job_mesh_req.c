/*
 * job_mesh_req.c — see job_mesh_req.h.
 */
#include "job_mesh_req.h"

#include "app.h"
#include "executor.h"
#include "http.h"
#include "job_mesh.h"

int job_mesh_for_request(struct http_req *req, const json_t *body,
                         struct ms_mesh *mesh)
{
    struct app *app = http_req_app(req);
    char id[65], msg[512] = "";
    enum store_err serr = STORE_OK;
    struct store_conn *c = store_acquire(app->store);
    enum job_mesh_rc rc =
        job_mesh_load(c, body, mesh, id, &serr, msg, sizeof msg);
    store_release(app->store, c);
    if (rc == JOB_MESH_NONE || rc == JOB_MESH_OK) {
        if (rc == JOB_MESH_OK && !executor_can(app->exec, EXECUTOR_CAN_MESH)) {
            ms_mesh_free(mesh);
            http_reply_problem(req, 422, "invalid-field", "chamber.mesh", NULL,
                               "chamber.mesh: this executor cannot run "
                               "mesh chambers; run millsim run --mesh "
                               "FILE");
            return -1;
        }
        return 0;
    }
    if (rc == JOB_MESH_STORE) {
        http_reply_store_error(req, serr, "read the mesh");
        return -1;
    }
    if (rc == JOB_MESH_UNKNOWN)
        http_reply_problem(req, 422, "invalid-field", "chamber.mesh", NULL,
                           "chamber.mesh: no mesh %s is stored (POST the "
                           "file to /v1/meshes first)",
                           id);
    else
        http_reply_problem(req, 422, "invalid-field", "chamber.mesh", NULL,
                           "chamber.mesh: %s", msg);
    return -1;
}
