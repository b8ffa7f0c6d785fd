// The Khronos glTF validator (npm gltf-validator, which .ci/test installs in
// .ci/node_modules) on one .gltf or .glb, its external resources (images)
// read from beside it.  Prints the validation report as JSON; exit status 0
// when it ran, 2 when it could not (unreadable asset, no validator).
"use strict";
const fs = require("fs");
const path = require("path");
const validator = require("gltf-validator");

const asset = process.argv[2];
const dir = path.dirname(path.resolve(asset));
validator.validateBytes(new Uint8Array(fs.readFileSync(asset)), {
    uri: path.basename(asset),
    maxIssues: 0,
    writeTimestamp: false,
    externalResourceFunction: (uri) => new Promise((resolve, reject) => {
        fs.readFile(path.resolve(dir, decodeURIComponent(uri)), (err, data) =>
            err ? reject(err.toString()) : resolve(new Uint8Array(data)));
    }),
}).then((report) => {
    process.stdout.write(JSON.stringify(report, null, 2) + "\n");
}, (error) => {
    process.stderr.write(String(error) + "\n");
    process.exit(2);
});
