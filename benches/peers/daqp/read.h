/*
 * The problem files' reader shared by windup's DAQP harnesses: whitespace-separated tokens
 * (what `peer_compare issue-export` and `prioritized_instructions export` write); any
 * parse error exits with status 2.
 */
#ifndef WINDUP_PEER_READ_H
#define WINDUP_PEER_READ_H

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static char *buf, *cur;

/* The whole file into `buf`, the tokens read from its start. */
static void load(const char *path){
    FILE *fp = fopen(path, "rb");
    if(!fp){ perror(path); exit(2); }
    fseek(fp, 0, SEEK_END); long sz = ftell(fp); fseek(fp, 0, SEEK_SET);
    buf = malloc(sz + 1);
    if(fread(buf, 1, sz, fp) != (size_t)sz){ fprintf(stderr, "read error\n"); exit(2); }
    buf[sz] = 0; fclose(fp); cur = buf;
}

static char *tok(void){
    while(*cur == ' ' || *cur == '\n' || *cur == '\t' || *cur == '\r') cur++;
    if(!*cur) return NULL;
    char *s = cur;
    while(*cur && *cur != ' ' && *cur != '\n' && *cur != '\t' && *cur != '\r') cur++;
    if(*cur) *cur++ = 0;
    return s;
}
static void expect(const char *w){
    char *t = tok();
    if(!t || strcmp(t, w)){ fprintf(stderr, "parse error: expected '%s', got '%s'\n", w, t ? t : "EOF"); exit(2); }
}
static int geti(void){ char *t = tok(); if(!t){ fprintf(stderr,"parse error: EOF\n"); exit(2);} return atoi(t); }
static double getd(void){
    char *t = tok(), *e;
    if(!t){ fprintf(stderr,"parse error: EOF\n"); exit(2); }
    double x = strtod(t, &e);
    if(*e){ fprintf(stderr, "parse error: bad number '%s'\n", t); exit(2); }
    return x;
}
static double *getvec(const char *key, int len){
    expect(key);
    double *x = malloc(sizeof(double) * (len > 0 ? len : 1));
    for(int i = 0; i < len; i++) x[i] = getd();
    return x;
}

#endif
