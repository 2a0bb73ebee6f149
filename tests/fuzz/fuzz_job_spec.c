/*
 * fuzz_job_spec.c — the job-spec decoder: the body of POST /v1/jobs as
 * the daemon reads it (json_loadb with JSON_REJECT_DUPLICATES, an object,
 * codec_spec_from_json, then ms_prepare, which every door calls before it
 * accepts a job: whether the media fit the placement lattice is decided
 * there, not by decoding). A refusal by either names what is wrong.
 * Properties of every accepted spec: it encodes; the encoding decodes
 * again to the same canonical text (what deduplication hashes, and what
 * the worker decodes: nothing accepted is lost); its cost estimate is a
 * finite number >= 0.
 */
#include <math.h>
#include <string.h>

#include "fuzz.h"
#include "millsim/codec/codec.h"
#include "millsim/codec/jsonout.h"
#include "millsim/dem/millsim.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    json_t *root = fuzz_json_object(data, size), *enc = NULL, *back = NULL;
    struct codec_error err;
    struct ms_spec spec, again;
    struct ms_setup *su = NULL;
    char *canon = NULL, *canon2 = NULL, *text = NULL, msg[256] = "";
    ms_err perr;
    double cost;

    if (root == NULL)
        return 0;
    if (codec_spec_from_json(root, &spec, &err) != 0) {
        /* A refusal names a field or says why. */
        FUZZ_ASSERT(err.message[0] != '\0');
        goto out;
    }
    if ((su = ms_prepare(&spec, &perr, msg, sizeof msg)) == NULL) {
        /* media that do not fit: refused naming the field */
        FUZZ_ASSERT(msg[0] != '\0');
        goto out;
    }
    cost = ms_spec_particle_steps(&spec);
    FUZZ_ASSERT(isfinite(cost) && cost >= 0.0);
    canon = codec_spec_canonical(&spec);
    enc = codec_spec_to_json(&spec);
    text = jsonout_dump(enc, NULL);
    FUZZ_ASSERT(canon != NULL && text != NULL);
    back = json_loads(text, JSON_REJECT_DUPLICATES, NULL);
    FUZZ_ASSERT(back != NULL);
    FUZZ_ASSERT(codec_spec_from_json(back, &again, &err) == 0);
    canon2 = codec_spec_canonical(&again);
    FUZZ_ASSERT(canon2 != NULL && strcmp(canon, canon2) == 0);
out:
    ms_setup_free(su);
    free(canon);
    free(canon2);
    free(text);
    json_decref(back);
    json_decref(enc);
    json_decref(root);
    return 0;
}
